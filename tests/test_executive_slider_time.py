"""Budgets counted at full speed (``sdi_hw.executive.slider_time``): the pendant's speed slider,
read again while a phase's deadline or a motion's budget runs, stretches what is left of it. A
slider lowered mid-phase used to stretch only the next phase's deadline, so the running phase
faulted with the arm merely slowed (issue 16: "timeouts scale, nothing faults").

Times here are lower bounds only (a loaded host can only make things later)."""

from __future__ import annotations

import asyncio
import time

import pytest
from doubles import executive_for, run_to_end

import sdi_hw.executive.slider_time as slider_time
from sdi_hw.config import load_scenario
from sdi_hw.executive.slider_time import full_speed_sleep, slider_timeout

RUN_TIMEOUT_S = 20.0


async def test_full_speed_time_counts_each_step_at_the_slowdown_of_its_start(monkeypatch):
    """One full-speed second: half of it at 100 %, the slider then at 25 %: 0.5 + 4 x 0.5 s."""
    slept: list[float] = []

    async def fake_sleep(s: float) -> None:
        slept.append(s)

    monkeypatch.setattr(slider_time.asyncio, "sleep", fake_sleep)
    await full_speed_sleep(lambda: 1.0 if sum(slept) < 0.5 - 1e-9 else 4.0, 1.0)
    assert sum(slept) == pytest.approx(2.5)
    assert max(slept) <= slider_time.TICK_S + 1e-12  # the slider is read at least this often


async def test_a_budget_stretches_when_the_slider_drops_after_it_started() -> None:
    """0.2 s at full speed; the slider falls to 25 % once the budget runs (its second read):
    about 0.05 + 0.15 x 4 s. A budget fixed at its start would end at 0.2 s."""
    reads = 0

    def slowdown() -> float:
        nonlocal reads
        reads += 1
        return 1.0 if reads < 2 else 4.0

    t0 = time.monotonic()
    with pytest.raises(TimeoutError):
        async with slider_timeout(slowdown, 0.2) as cm:
            await asyncio.Event().wait()
    assert cm.expired()
    assert time.monotonic() - t0 > 0.4


async def test_a_budget_not_used_up_lets_its_body_finish() -> None:
    async with slider_timeout(lambda: 20.0, 0.01) as cm:
        await asyncio.sleep(0)
    assert not cm.expired()


def _executive(deadlines_s: dict[str, float]):
    fast = {"speeds": {"travel_mm_s": 500, "approach_mm_s": 250, "search_mm_s": 50}}
    cell, _sink, ex = executive_for(load_scenario("card", fast), deadlines_s=deadlines_s)
    return cell, ex


async def test_a_slider_lowered_mid_phase_stretches_the_running_phases_deadline() -> None:
    """Approach's deadline 0.2 s; the slider goes to 25 % 0.1 s into it: the deadline ends
    about 0.1 + 0.1 x 4 s in, named with the slider (before: a fault at 0.2 s)."""
    cell, ex = _executive({"approach": 0.2})
    cell.block_from = "approach"
    loop = asyncio.get_running_loop()
    orig = cell.on_state

    def on_state(state: str) -> None:
        orig(state)
        if state == "approach":
            loop.call_later(0.1, setattr, ex.raw_devices.arm, "speed_slider", 0.25)

    cell.on_state = on_state  # type: ignore[method-assign]
    summary = await run_to_end(ex, RUN_TIMEOUT_S)
    assert summary.stopped_in == "approach" and summary.fault["kind"] == "StepTimeout"
    err = summary.fault["error"]
    assert "deadline of 0.2 s at full speed (the speed slider now at 25 %)" in err, err
    assert summary.phases_s["approach"] > 0.35, summary.phases_s


async def test_at_full_speed_the_deadline_is_the_deadline() -> None:
    cell, ex = _executive({"approach": 0.05})
    cell.block_from = "approach"
    summary = await run_to_end(ex, RUN_TIMEOUT_S)
    assert summary.fault["kind"] == "StepTimeout"
    assert summary.fault["error"].endswith("deadline of 0.1 s at full speed"), summary.fault
