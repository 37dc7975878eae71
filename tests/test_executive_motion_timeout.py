"""A motion that outruns its time budget is a typed fault naming the motion, not a bare
``TimeoutError`` (vertical trial #10 of session 2 ended ``fault: TimeoutError:`` in tilt)."""

from __future__ import annotations

import asyncio

from doubles import ListSink, default_cell, devices_for, plan_for

import sdi_hw.executive.motion as motion
from sdi_hw.config import load_scenario
from sdi_hw.executive.machine import Executive


async def _run(devices, sc, cell):
    ex = Executive(devices, sc, plan_for(sc), sink=ListSink(cell))
    try:
        async with asyncio.timeout(60.0):
            return await ex.run()
    finally:
        await ex.close()


async def test_a_servo_stream_past_its_budget_is_a_motion_timeout_naming_it(monkeypatch):
    sc = load_scenario("card")
    cell = default_cell(sc)
    # the arm double streams 10x faster than planned: a budget of 1/100 of the plan runs out
    # (the linear moves keep their own budgets)
    monkeypatch.setattr(motion, "STREAM_TIME_SLACK", 0.01)
    monkeypatch.setattr(motion, "MOTION_MARGIN_S", 0.0)
    summary = await _run(devices_for(cell), sc, cell)
    assert not summary.success
    assert summary.stopped_in == "tilt"
    assert summary.fault["kind"] == "MotionTimeout"
    err = summary.fault["error"]
    assert err.startswith("tilt: servo stream of ") and "not done after" in err
    assert "planned at" in err and "TCP at (" in err


async def test_the_speed_slider_stretches_a_motion_budget(monkeypatch):
    # The same budget as above (1/100 of the plan, the double 10x faster than planned) with
    # the pendant's slider at 5 %: stretched x20, the stream is within it and the run ends.
    sc = load_scenario("card")
    cell = default_cell(sc)
    monkeypatch.setattr(motion, "STREAM_TIME_SLACK", 0.01)
    monkeypatch.setattr(motion, "MOTION_MARGIN_S", 0.0)
    devices = devices_for(cell)
    devices.arm.speed_slider = 0.05
    summary = await _run(devices, sc, cell)
    assert summary.fault is None or summary.fault["kind"] != "MotionTimeout", summary.fault
    assert summary.stopped_in != "tilt"
