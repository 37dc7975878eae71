"""The event loop every ``sdi`` process runs on: uvloop where it is installed, else asyncio's.

A 500 Hz RTDE stream wakes the loop once a package. asyncio's own loop spends most of a
package's cost in its Python scheduling code (``_run_once``, the selector wrapper, the
transport's read callback), not in the driver: about 5-9 % of a core on the cell's 2-core PC
against 4 % on uvloop, where that code is C (``bench/ur_vs_ur_rtde.py``). Nothing in the
stack depends on which loop runs it: libuv rounds timers to the millisecond, and every
timer here is a timeout, a poll or a retry of 10 ms or more; streams are paced by arrivals.

``SDI_EVENT_LOOP=asyncio`` runs a process on asyncio's loop instead (to compare, or to
debug with asyncio's debug mode).
"""

from __future__ import annotations

import asyncio
import contextlib
import os
from collections.abc import Coroutine, Iterator
from typing import Any, TypeVar

from sdi_hw.errors import ConfigError

T = TypeVar("T")

#: The environment variable that picks the loop.
ENV = "SDI_EVENT_LOOP"
CHOICES = ("uvloop", "asyncio")


def chosen() -> str:
    """The loop this process runs on: ``SDI_EVENT_LOOP``, uvloop by default, asyncio's when
    uvloop is not installed (it has no Windows build)."""
    want = os.environ.get(ENV, "").strip() or "uvloop"
    if want not in CHOICES:
        raise ConfigError(f"{ENV}={want!r}: expected one of {', '.join(CHOICES)}")
    if want == "uvloop":
        try:
            import uvloop  # noqa: F401
        except ImportError:
            return "asyncio"
    return want


def run(main: Coroutine[Any, Any, T]) -> T:
    """``asyncio.run(main)`` on the chosen loop."""
    try:
        name = chosen()
    except ConfigError:
        main.close()
        raise
    if name == "uvloop":
        import uvloop

        with asyncio.Runner(loop_factory=uvloop.new_event_loop) as runner:
            return runner.run(main)
    return asyncio.run(main)


@contextlib.contextmanager
def cancel_not_swallowed() -> Iterator[None]:
    """Raise ``CancelledError`` after the block when the task was cancelled during it and the
    block returned anyway: a library swallowed the cancellation. pymodbus awaits its replies
    with ``asyncio.wait_for``, which on Python 3.11 drops an outer cancellation when the reply
    lands in the same loop pass; a 2F keep-alive poll cancelled that way ran on, and the health
    watcher's teardown waited for it for good (a Table I trial hung after ``done``, session
    13). Counted against the task's ``cancelling()`` at the start, so cleanup code already
    running under a cancellation is not cut short."""
    task = asyncio.current_task()
    before = task.cancelling() if task is not None else 0
    yield
    if task is not None and task.cancelling() > before:
        raise asyncio.CancelledError
