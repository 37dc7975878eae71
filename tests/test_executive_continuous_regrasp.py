"""The continuous regrasp (``CellOptions.regrasp_continuous``, ``executive/streamed.py``) against
the doubles: one servo stream and a stream of 2F targets, no gripper move waited on between
chunks; the arm slaved to the opening the gripper reports (slow fingers slow the arm, stuck
fingers are a named ``MotionTimeout`` with the arm stopped)."""

from __future__ import annotations

import numpy as np
from doubles import executive_for, plan_for, run_to_end
from scipy.spatial.transform import Rotation

from sdi_hw.config import load_scenario
from sdi_hw.executive.options import CellOptions
from sdi_hw.executive.streamed import END_TOL_MM

FAST = {"speeds": {"travel_mm_s": 500, "approach_mm_s": 250, "search_mm_s": 50}}
CONTINUOUS = CellOptions(regrasp_continuous=True)
RUN_TIMEOUT_S = 60.0


def setup(options: CellOptions = CONTINUOUS, speeds: dict | None = None):
    sc = load_scenario("card", {"speeds": {**FAST["speeds"], **(speeds or {})}})
    return (sc, *executive_for(sc, options=options))


async def run(ex):
    return await run_to_end(ex, RUN_TIMEOUT_S)


async def test_the_regrasp_is_one_stream_of_the_arm_and_one_of_the_fingers() -> None:
    sc, cell, sink, ex = setup(speeds={"regrasp_deg_s": 30})
    states: list[str] = []
    orig = cell.on_state

    def on_state(state: str) -> None:
        orig(state)
        states.append(state)

    seen: dict[str, list[str]] = {}
    orig_enter = cell.enter

    async def enter(device: str, command: str, gated: bool = True, **args):
        seen.setdefault(cell.state, []).append(f"{device}.{command}")
        await orig_enter(device, command, gated, **args)

    cell.on_state = on_state  # type: ignore[method-assign]
    cell.enter = enter  # type: ignore[method-assign]
    summary = await run(ex)
    assert summary.success, summary.fault
    regrasp = seen["regrasp"]
    assert regrasp.count("arm.servo_follow") == 1 and "arm.servo_path" not in regrasp
    assert "gripper.move" not in regrasp  # no move waited on: targets only
    assert regrasp.count("gripper.aim") > 20
    aims = sink.topic("/gripper/aim")
    ends = [a["width_mm"] for a in aims]
    plan = plan_for(sc)
    planned = [w.opening_mm for w in plan.path if w.primitive == "regrasp"]
    assert abs(ends[-1] - max(planned)) <= END_TOL_MM  # the fingers got to the end


async def test_slow_fingers_slow_the_arm_and_it_never_runs_ahead_of_them() -> None:
    """Fingers at 7 mm/s, the plan wanting ~15 (69 deg of psi at 30 deg/s, 33.6 mm): the arm
    waits for them, never further along the path than the opening they report allows."""
    sc, cell, _sink, ex = setup(speeds={"regrasp_deg_s": 30})
    cell.finger_speed_mm_s = 7.0
    summary = await run(ex)
    assert summary.success, summary.fault
    ws = sorted((w for w in plan_for(sc).path if w.primitive == "regrasp"), key=lambda w: w.psi_deg)
    psis, openings = [w.psi_deg for w in ws], [w.opening_mm for w in ws]
    planned_s = (psis[-1] - psis[0]) / 30
    assert summary.phases_s["regrasp"] > 1.5 * planned_s  # the fingers' pace, not the plan's
    # The regrasp turns the tool by psi: the turn since the stream's first pose tells how far
    # along the path the arm is; the opening planned there may lead the reported one by the
    # tolerance, and at the end by END_TOL_MM (fingers that close enough to the end let the
    # arm finish; 0.3 mm of that is for the estimate).
    r0 = Rotation.from_rotvec(cell.followed[0][1][3:])
    for width, pose in cell.followed:
        turned = np.degrees((Rotation.from_rotvec(pose[3:]) * r0.inv()).magnitude())
        ahead = float(np.interp(psis[0] + turned, psis, openings)) - width
        assert ahead <= CONTINUOUS.follow_tol_mm + END_TOL_MM, (width, turned)


async def test_stuck_fingers_end_in_a_named_motion_timeout_with_the_arm_stopped() -> None:
    _sc, cell, _sink, ex = setup(speeds={"regrasp_deg_s": 90})
    cell.finger_speed_mm_s = 1e-6
    summary = await run(ex)
    assert summary.stopped_in == "regrasp" and summary.fault["kind"] == "MotionTimeout"
    assert "the arm slaved to the fingers" in summary.fault["error"], summary.fault
    assert cell.commands("arm")[-1] == "stop" or "stop" in cell.commands("arm")[-3:]


async def test_the_chunked_regrasp_stays_the_default() -> None:
    _sc, cell, _sink, ex = setup(CellOptions(), speeds={"regrasp_deg_s": 90})
    summary = await run(ex)
    assert summary.success, summary.fault
    assert "servo_follow" not in cell.commands("arm")
    assert "aim" not in cell.commands("gripper")
