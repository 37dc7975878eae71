"""The dry cell's spring push in force mode (``variants.spring_push_force_n``): compliant along
the push alone, in a task frame whose x points at G; the distance gone is measured and moves
G; a spring that holds short of the push is a named timeout with the arm stopped; an abort
stops it (doubles, the real planner)."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest
from doubles import ListSink, default_cell, devices_for
from scipy.spatial.transform import Rotation

from sdi_hw.config import load_scenario
from sdi_hw.executive.checks import checked_run
from sdi_hw.executive.errors import ScenarioRefused
from sdi_hw.executive.machine import Executive

SPEEDS = {"travel_mm_s": 500, "approach_mm_s": 250, "search_mm_s": 50, "tuck_deg_s": 60}
RUN_TIMEOUT_S = 20.0


def _setup(force_n: float = 10.0):
    sc = load_scenario("drycell", {"speeds": SPEEDS, "variants": {"spring_push_force_n": force_n}})
    cell = default_cell(sc)
    sink = ListSink(cell)
    ex = Executive(devices_for(cell), sc, None, sink=sink)
    return sc, cell, sink, ex


def _calls(cell, command):
    return [(i, a) for i, (d, c, a) in enumerate(cell.calls) if d == "arm" and c == command]


async def test_the_push_is_compliant_along_the_floor_towards_g_and_moves_g():
    sc, cell, sink, ex = _setup()
    before = []
    push_now = ex.proc.force_push

    async def pushing(*args):
        before.append(ex.proc.learned.contact_frame)
        return await push_now(*args)

    ex.proc.force_push = pushing
    try:
        async with asyncio.timeout(RUN_TIMEOUT_S):
            summary = await ex.run()
    finally:
        await ex.close()
    assert summary.success, summary.fault
    [(i, fm)] = _calls(cell, "force_mode")
    # no linear move for the push: the last arm command before it is tilt2's stream
    assert [c for d, c, _ in cell.calls[:i] if d == "arm"][-1] == "servo_path"
    assert fm["wrench"] == [10.0, 0, 0, 0, 0, 0] and fm["selection"] == [1, 0, 0, 0, 0, 0]
    assert fm["limits"][0] == pytest.approx(sc.speeds.search_mm_s / 1e3)
    [frame] = before
    x = Rotation.from_rotvec(fm["frame"][3:]).as_matrix()[:, 0]
    assert x == pytest.approx(-np.asarray(frame.floor_dir), abs=1e-9)
    # The arm is stopped right after (a stop ends force mode); nothing but the stop between.
    after = [c for d, c, _ in cell.calls[i + 1 :] if d == "arm"]
    assert after[0] == "stop"
    push = next(m for m in sink.topic("/log") if m["message"] == "force push")
    assert push["mm"] >= sc.variants.spring_push_mm
    # G moved with the part by what the push measured, not by what it asked.
    g0, g1 = np.asarray(frame.origin), np.asarray(ex.proc.learned.contact_frame.origin)
    assert np.linalg.norm(g1 - g0) * 1e3 == pytest.approx(push["mm"], abs=1e-3)
    assert (g1 - g0) @ np.asarray(frame.floor_dir) < 0


async def test_a_spring_that_holds_short_of_the_push_faults_named_with_the_arm_stopped():
    _sc, cell, _sink, ex = _setup()
    cell.force_holds_at_mm = 2.0
    try:
        async with asyncio.timeout(RUN_TIMEOUT_S):
            summary = await ex.run()
    finally:
        await ex.close()
    assert summary.state == "fault" and summary.stopped_in == "tilt2"
    assert "force push of 4 mm at 10 N: 2.0 mm gone" in summary.fault["error"]
    [(i, _)] = _calls(cell, "force_mode")
    assert any(j > i for j, _ in _calls(cell, "stop"))


async def test_an_abort_during_the_push_stops_the_arm():
    _sc, cell, _sink, ex = _setup()
    cell.force_holds_at_mm = 1.0  # the push never ends by itself: the abort ends it
    pushing = asyncio.Event()
    arm = ex.raw_devices.arm
    start = arm.force_mode

    async def started(*args, **kwargs):
        await start(*args, **kwargs)
        pushing.set()

    arm.force_mode = started
    task = asyncio.create_task(ex.run())
    try:
        async with asyncio.timeout(RUN_TIMEOUT_S):
            await pushing.wait()
            n = len(cell.calls)
            assert await ex.request_abort("test")
            summary = await task
    finally:
        await ex.close()
    assert summary.state == "aborted" and summary.stopped_in == "tilt2"
    assert ("arm", "stop") in [(d, c) for d, c, _ in cell.calls[n:]]
    assert ("arm", "force_mode") not in [(d, c) for d, c, _ in cell.calls[n:]]


@pytest.mark.parametrize(
    ("variants", "match"),
    [
        ({"spring_push_mm": 0.0, "spring_push_force_n": 10.0}, "needs a push"),
        ({"spring_push_force_n": 60.0}, "below thresholds.max_force_n"),
    ],
)
def test_a_force_push_the_run_cannot_make_is_refused(variants, match):
    sc = load_scenario("drycell", {"variants": variants})
    with pytest.raises(ScenarioRefused, match=match):
        checked_run(sc, None)
