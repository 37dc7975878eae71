"""Facts about transitions 0.9.3's AsyncMachine the executive relies on (ecosystem.md (c)).

If an upgrade changes any of these (0.9.4 is to stop swallowing outside cancellation, upstream
issue #704 / PR #712), this file fails first, and ``executive.machine``'s runner must be looked
at again.
"""

from __future__ import annotations

import asyncio

import transitions
from transitions.extensions.asyncio import AsyncMachine, AsyncTimeout
from transitions.extensions.states import add_state_features


@add_state_features(AsyncTimeout)
class _M(AsyncMachine):
    pass


class Model:
    def __init__(self) -> None:
        self.started = asyncio.Event()
        self.cancelled = False

    async def on_enter_working(self) -> None:
        self.started.set()
        try:
            await asyncio.sleep(10)
        except asyncio.CancelledError:
            self.cancelled = True
            raise


def machine(model: Model, timeout: float = 0) -> _M:
    working = {"name": "working"}
    if timeout:
        working.update(timeout=timeout, on_timeout="timed_out")
    return _M(
        model=model,
        states=["idle", working, "aborted", "failed"],
        transitions=[
            ["go", "idle", "working"],
            ["abort", "working", "aborted"],
            ["timed_out", "working", "failed"],
        ],
        initial="idle",
        queued=False,
        auto_transitions=False,
    )


def test_pinned_version():
    assert transitions.__version__ == "0.9.3"


async def test_outside_timeout_is_swallowed():
    """asyncio.timeout around a trigger raises nothing: the trigger returns False and the
    state stays where it was, with nothing running (the bug the runner works around)."""
    m = Model()
    machine(m)
    raised = False
    try:
        async with asyncio.timeout(0.05):
            result = await m.go()
    except TimeoutError:
        raised = True
    assert not raised
    assert result is False
    assert m.state == "working" and m.cancelled


async def test_task_cancel_ends_the_task_normally():
    m = Model()
    machine(m)
    task = asyncio.create_task(m.go())
    async with asyncio.timeout(5):
        await m.started.wait()
    task.cancel()
    result = await task
    assert result is False and not task.cancelled() and m.state == "working"


async def test_abort_from_another_task_cancels_the_running_callback():
    m = Model()
    machine(m)
    task = asyncio.create_task(m.go())
    async with asyncio.timeout(5):
        await m.started.wait()
        assert await m.abort() is True
        assert await task is False
    assert m.state == "aborted" and m.cancelled


async def test_state_timeout_cancels_the_callback_and_fires_its_trigger():
    m = Model()
    machine(m, timeout=0.05)
    async with asyncio.timeout(5):
        assert await m.go() is False
    assert m.state == "failed" and m.cancelled
