"""The executive's state machine against the in-process doubles: full runs, abort in each
state, faults and retries, guards that never trip, refusals before anything moves."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest
from doubles import ListSink, default_cell, devices_for, executive_for, plan_for, run_to_end

from sdi_hw.config import load_scenario, scenario_names
from sdi_hw.executive.errors import ExecutiveError, ScenarioRefused
from sdi_hw.executive.machine import Executive
from sdi_hw.executive.procedure import PHASES
from sdi_hw.executive.states import RETREAT_SAFE
from sdi_hw.executive.trajectory import to_matrix

FAST = {
    "speeds": {
        "travel_mm_s": 500,
        "approach_mm_s": 250,
        "search_mm_s": 50,
        "tilt_deg_s": 90,
        "regrasp_deg_s": 90,
        "tuck_deg_s": 90,
    }
}

#: Generous: the doubles finish a run in well under a second; the other core may be busy.
RUN_TIMEOUT_S = 20.0


def setup(name: str = "card", overrides: dict | None = None, **kw):
    sc = load_scenario(name, {**FAST, **(overrides or {})})
    return (sc, *executive_for(sc, **kw))


async def run(ex: Executive):
    return await run_to_end(ex, RUN_TIMEOUT_S)


def states_entered(sink: ListSink) -> list[str]:
    return [m["to"] for m in sink.topic("/executive/state")]


@pytest.mark.parametrize("name", scenario_names())
async def test_full_insertion_each_scenario(name):
    _sc, cell, sink, ex = setup(name)
    summary = await run(ex)
    assert summary.success, summary.fault
    assert states_entered(sink) == [*PHASES, "done"]
    assert set(summary.phases_s) == set(PHASES)
    assert summary.cycle_s is not None and summary.cycle_s > 0
    assert summary.regrasp_s == pytest.approx(summary.phases_s["regrasp"])
    # Every command sent is on /commands, in the order the devices saw them.
    sent = [(m["device"], m["command"]) for m in sink.topic("/commands")]
    seen = [(d, c) for d, c, _ in cell.calls]
    rename = {"ft": "ft300"}
    assert sent == [(rename.get(d, d), c) for d, c in seen]
    assert sink.topic("/ft300/wrench") and sink.topic("/ur/tcp_pose")
    # Three guarded moves tripped (edge search, contact down, contact side), two tares.
    assert cell.commands("arm").count("move_until") == 3
    assert cell.commands("ft").count("tare") == 2


async def test_regrasp_coordinates_the_arm_stream_and_the_opening():
    sc, cell, sink, ex = setup("card")
    await run(ex)
    regrasp = [(d, c, a) for d, c, a in cell.calls if cell and (d, c) != ("ft", "tare")]
    # In regrasp the gripper gets increasing openings, each with an arm stream beside it.
    plan = ex.plan
    widths = [a["width_mm"] for d, c, a in regrasp if d == "gripper" and c == "move"]
    last = max(w.opening_mm for w in plan.path if w.primitive == "regrasp")
    assert any(w == pytest.approx(last) for w in widths)
    seg = [m for m in sink.topic("/executive/segment") if m["primitive"] == "regrasp"]
    assert len(seg) >= 2
    assert seg[-1]["psi_deg"][-1] == pytest.approx(90 - sc.plan.eps1_deg)


async def test_streams_keep_theta_and_psi_within_the_rate():
    # The container lid's tuck turns ψ 14° over 1.3° of θ: timed by θ alone, the tool turned
    # at 95°/s for a 10°/s tuck (protective stops at its start in the Table I trials).
    sc = load_scenario("lid", {"speeds": {**FAST["speeds"], "tuck_deg_s": 10}})
    cell = default_cell(sc)
    sink = ListSink(cell)
    ex = Executive(devices_for(cell), sc, None, sink=sink)  # the real planner's path
    summary = await run(ex)
    assert summary.success, summary.fault
    sp = sc.speeds
    rate = {"regrasp": sp.regrasp_deg_s, "tuck": sp.tuck_deg_s}
    segs = sink.topic("/executive/segment")
    for m in segs:
        dt = np.diff(m["t_s"])
        step = np.maximum(np.abs(np.diff(m["theta_deg"])), np.abs(np.diff(m["psi_deg"])))
        assert (step <= rate.get(m["primitive"], sp.tilt_deg_s) * dt + 1e-6).all(), m
    tuck = [m for m in segs if m["primitive"] == "tuck"]
    span = [abs(m[k][-1] - m[k][0]) for m in tuck[-1:] for k in ("theta_deg", "psi_deg")]
    assert span[1] > 5 * span[0]  # the case that matters: ψ leads
    assert tuck[-1]["t_s"][-1] >= span[1] / sp.tuck_deg_s - 1e-6


@pytest.mark.parametrize("state", PHASES)
async def test_abort_in_each_state(state):
    _sc, cell, sink, ex = setup("card")
    cell.block_from = state
    task = asyncio.create_task(ex.run())
    try:
        async with asyncio.timeout(RUN_TIMEOUT_S):
            await cell.blocked.wait()
            n_before = len(cell.calls)
            assert await ex.request_abort("test")
            summary = await task
    finally:
        await ex.close()
    assert summary.state == "aborted" and summary.stopped_in == state
    after = cell.calls[n_before:]
    cmds = [(d, c) for d, c, _ in after]
    assert cmds[0] == ("arm", "stop")
    assert ("gripper", "stop") in cmds
    # The gripper holds: it is never told to move (open) after the abort.
    assert ("gripper", "move") not in cmds
    retreated = ("arm", "move_l") in cmds
    assert retreated == (state in RETREAT_SAFE)
    assert states_entered(sink)[-1] == "aborted"


async def test_retry_after_a_failed_locate_resumes_there():
    _sc, cell, sink, ex = setup("card")
    hole = cell.hole_pose
    cell.hole_pose = None
    summary = await run(ex)
    assert summary.state == "fault" and summary.stopped_in == "locate_hole"
    assert summary.fault["kind"] == "NotSeen"
    assert "hole" in summary.fault["error"]
    assert "tcp_pose" in summary.fault["readings"]
    grasps = cell.commands("arm").count("move_until")
    cell.hole_pose = hole
    try:
        async with asyncio.timeout(RUN_TIMEOUT_S):
            summary = await ex.request_retry()
    finally:
        await ex.close()
    assert summary.success and summary.attempts == 2
    entered = states_entered(sink)
    assert entered[entered.index("retry") + 1] == "locate_hole"
    # No second edge search: the part stayed in the gripper.
    assert cell.commands("arm").count("move_until") == grasps + 2


async def test_a_retry_asked_while_the_fault_is_handled_waits_for_the_arm_to_stop():
    # The fault's handling stops the arm; a retry asked meanwhile (the operator quick, or a
    # test that saw the state "fault") used to cancel that stop: a new trigger cancels the
    # one in progress.
    _sc, cell, _sink, ex = setup("card")
    hole = cell.hole_pose
    cell.hole_pose = None
    arm = ex.raw_devices.arm
    stop = arm.stop
    stopping, release = asyncio.Event(), asyncio.Event()
    stopped_in: list[str] = []

    async def slow_stop(decel_m_s2):
        if not stopped_in:
            stopping.set()
            await release.wait()
        await stop(decel_m_s2)
        stopped_in.append(ex.state)

    arm.stop = slow_stop
    first = asyncio.create_task(ex.run())
    try:
        async with asyncio.timeout(RUN_TIMEOUT_S):
            await stopping.wait()
            assert ex.state == "fault"
            cell.hole_pose = hole
            retry = asyncio.create_task(ex.request_retry())
            await asyncio.sleep(0)
            release.set()
            assert (await first).state == "fault"
            summary = await retry
    finally:
        await ex.close()
    assert stopped_in and stopped_in[0] == "fault"  # the fault's stop ran to its end
    assert summary.success and summary.attempts == 2


async def test_retry_after_a_fault_in_tilt_resumes_at_the_approach():
    _sc, cell, sink, ex = setup("card")
    cell.fail[("arm", "servo_path")] = RuntimeError("RTDE connection dropped")
    summary = await run(ex)
    assert summary.state == "fault" and summary.stopped_in == "tilt"
    assert "RTDE connection dropped" in summary.fault["error"]
    grasps = cell.commands("gripper").count("move")
    try:
        async with asyncio.timeout(RUN_TIMEOUT_S):
            summary = await ex.request_retry()
    finally:
        await ex.close()
    assert summary.success
    entered = states_entered(sink)
    assert entered[entered.index("retry") + 1] == "approach"
    # The grasp made at δ0 is kept: the fingers only move again in the regrasp and release.
    assert "grasp" not in entered[entered.index("retry") :]
    assert cell.commands("gripper").count("move") > grasps


async def test_retry_after_a_fault_in_regrasp_restarts_from_the_start():
    _sc, cell, sink, ex = setup("card")
    cell.block_from = "regrasp"
    task = asyncio.create_task(ex.run())
    try:
        async with asyncio.timeout(RUN_TIMEOUT_S):
            await cell.blocked.wait()
            assert await ex.request_abort("test")
            summary = await task
            assert summary.stopped_in == "regrasp"
            cell.block_from = None
            summary = await ex.request_retry()
    finally:
        await ex.close()
    assert summary.success
    entered = states_entered(sink)
    assert entered[entered.index("retry") + 1] == "locate_part"


async def test_a_guard_that_never_trips_times_out_with_a_clear_error():
    _sc, cell, _sink, ex = setup("card")
    cell.contacts_mm[("contact_g", 0)] = None  # the floor is never found
    summary = await run(ex)
    assert summary.state == "fault" and summary.stopped_in == "contact_g"
    assert summary.fault["kind"] == "GuardNotTripped"
    msg = summary.fault["error"]
    assert "contact_down" in msg and "threshold 4.00 N" in msg and "largest reading" in msg
    # The arm's guarded move gave up (it stops itself), then the fault handling stopped it.
    assert cell.commands("arm")[-2:] == ["move_until", "stop"]


async def test_missing_part_is_a_fault_naming_the_gripper():
    _sc, cell, _sink, ex = setup("card")
    cell.object_width_mm = None
    summary = await run(ex)
    assert summary.stopped_in == "grasp" and summary.fault["kind"] == "NoObjectInGripper"


async def test_force_limit_during_tilt_is_a_fault_with_readings():
    _sc, cell, _sink, ex = setup("card", {"thresholds": {"max_force_n": 20.0}})
    orig = cell.on_state

    def on_state(state: str) -> None:
        orig(state)
        if state == "tilt":
            cell.static_force_n = (0.0, 0.0, 30.0)

    cell.on_state = on_state  # type: ignore[method-assign]
    summary = await run(ex)
    assert summary.stopped_in == "tilt" and summary.fault["kind"] == "ForceLimitExceeded"
    assert summary.fault["readings"]["force_n"] == pytest.approx([0.0, 0.0, 30.0], abs=1e-6) or (
        np.linalg.norm(summary.fault["readings"]["force_n"]) == pytest.approx(30.0)
    )


async def test_state_deadline_fires_a_fault():
    _sc, cell, _sink, ex = setup("card", deadlines_s={"approach": 0.05})
    cell.block_from = "approach"
    summary = await run(ex)
    assert summary.state == "fault" and summary.stopped_in == "approach"
    assert summary.fault["kind"] == "StepTimeout" and "0.1 s" in summary.fault["error"]


async def test_state_deadlines_stretch_with_the_speed_slider():
    # The pendant's slider at 25 %: every motion takes four times as long, so does the
    # deadline (counted at full speed: ``slider_time``; a slider moved mid-phase is
    # tests/test_executive_slider_time.py's).
    _sc, cell, _sink, ex = setup("card", deadlines_s={"approach": 0.05})
    ex.raw_devices.arm.speed_slider = 0.25
    cell.block_from = "approach"
    summary = await run(ex)
    assert summary.stopped_in == "approach" and summary.fault["kind"] == "StepTimeout"
    assert "(the speed slider now at 25 %)" in summary.fault["error"], summary.fault["error"]
    assert summary.phases_s["approach"] > 0.15, summary.phases_s  # 0.05 s x 4


async def test_protective_stop_faults_and_blocks_retry():
    _sc, cell, _sink, ex = setup("card")
    orig = cell.on_state

    def on_state(state: str) -> None:
        orig(state)
        if state == "regrasp":
            cell.safety = "protective stop"

    cell.on_state = on_state  # type: ignore[method-assign]
    summary = await run(ex)
    assert summary.stopped_in == "regrasp" and summary.fault["kind"] == "ArmSafetyStop"
    with pytest.raises(Exception, match="protective stop"):
        await ex.request_retry()
    await ex.close()


async def test_cancelling_the_caller_aborts_safely_and_reraises():
    _sc, cell, _sink, ex = setup("card")
    cell.block_from = "tilt"
    task = asyncio.create_task(ex.run())
    async with asyncio.timeout(RUN_TIMEOUT_S):
        await cell.blocked.wait()
    n = len(cell.calls)
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    await ex.close()
    assert ex.state == "aborted"
    assert ("arm", "stop") in [(d, c) for d, c, _ in cell.calls[n:]]


@pytest.mark.parametrize(
    "overrides, match",
    [
        ({"variants": {"pre_tilt_deg": 80}}, "pre_tilt_deg"),
        ({"variants": {"push_slide_mm": 50}}, "push_slide_mm"),
        ({"gripper": {"max_opening_mm": 20}}, "max_opening_mm"),
    ],
)
async def test_bad_scenario_values_are_refused_before_anything_moves(overrides, match):
    sc = load_scenario("card", overrides)
    cell = default_cell(sc)
    with pytest.raises(ScenarioRefused, match=match):
        Executive(devices_for(cell), sc, plan_for(sc))
    assert cell.calls == []


async def test_infeasible_plan_is_refused():
    sc = load_scenario("card")
    plan = plan_for(sc)
    plan.feasible, plan.reason = False, "theta_l > theta_u"
    with pytest.raises(ScenarioRefused, match="theta_l > theta_u"):
        Executive(devices_for(default_cell(sc)), sc, plan)


async def test_snapshot_for_the_progress_line():
    sc, _cell, _sink, ex = setup("card")
    snap = ex.snapshot()
    assert snap["state"] == "idle" and snap["theta_deg"] == 90.0 and snap["force_n"] is None
    await run(ex)
    snap = ex.snapshot()
    assert snap["state"] == "done" and snap["theta_deg"] == pytest.approx(0.0)
    assert snap["psi_deg"] == pytest.approx(90 - sc.plan.eps1_deg)


@pytest.mark.parametrize("name", scenario_names())
async def test_full_insertion_with_the_real_planner(name):
    """plan=None: the executive asks ``sdi_hw.planner`` and follows its tool convention."""
    sc = load_scenario(name, FAST)
    cell = default_cell(sc)
    sink = ListSink(cell)
    ex = Executive(devices_for(cell), sc, None, sink=sink)
    summary = await run(ex)
    assert summary.success, summary.fault
    # The grasp and the first planned pose agree: the tool turned only as the plan says.
    w0 = ex.plan.path[0]
    frame = ex.proc.learned.frame
    assert frame is not None
    planned = ex.plan.tcp_pose(w0, frame)
    grasp = to_matrix(ex.proc.learned.grasp_tcp)
    part = ex.proc.learned.part_pose
    # Same tool-in-part rotation at the grasp as the plan has at θ = 90°, ψ = 0.
    in_part = ex.proc.grasp_in_part()
    assert np.allclose(np.linalg.inv(part) @ grasp, in_part, atol=1e-6)
    assert planned.shape == (4, 4)


async def test_retry_is_refused_unless_aborted_or_faulted():
    _sc, _cell, _sink, ex = setup("card")
    with pytest.raises(ExecutiveError, match="only after an abort or a fault"):
        await ex.request_retry()
    assert await ex.request_abort() is False  # nothing to abort in idle


@pytest.mark.parametrize("real", [False, True])
def test_the_grasp_sits_delta0_below_the_top_edge_with_fingers_down_the_part(real):
    from sdi_hw.executive.procedure import Procedure

    sc = load_scenario("card")
    plan = None if real else plan_for(sc)
    if plan is None:
        from sdi_hw.planner import plan as make_plan

        plan = make_plan(sc)
    proc = Procedure(devices_for(default_cell(sc)), sc, plan)
    t = proc.grasp_in_part()
    assert np.allclose(t[:3, 3], (0.0, 0.0, -plan.delta0_mm / 1e3), atol=1e-9)
    assert np.allclose(t[:3, 2], (0.0, 0.0, -1.0), atol=1e-9)  # fingers point down the part


async def test_the_configured_guard_direction_is_the_one_measured():
    # The floor pushes back along +y of the task plane; a guard told to look along -y never
    # sees it, and says so.
    _sc, _cell, _sink, ex = setup(
        "card", {"thresholds": {"contact_down": {"threshold_n": 4.0, "direction": [0, -1, 0]}}}
    )
    summary = await run(ex)
    assert summary.stopped_in == "contact_g" and summary.fault["kind"] == "GuardNotTripped"
    assert "contact_down" in summary.fault["error"]
    # Along +y it trips as the default (against the motion) does.
    _sc, _cell, _sink, ex = setup(
        "card", {"thresholds": {"contact_down": {"threshold_n": 4.0, "direction": [0, 1, 0]}}}
    )
    assert (await run(ex)).success


async def test_a_fixed_grasp_tuck_opens_the_gripper_along_the_arm_stream():
    # The lego's tuck (the real planner: finger #1 stays where it holds the block, the fingers
    # open as B slides down finger #2): gripper moves interleaved with the tuck's streams.
    # (10°/s: the chunks are 2.5° of the ~19° tuck; the doubles do not wait for the time)
    sc = load_scenario("lego", {"speeds": {**FAST["speeds"], "tuck_deg_s": 10}})
    cell = default_cell(sc)
    sink = ListSink(cell)
    ex = Executive(devices_for(cell), sc, None, sink=sink)
    summary = await run(ex)
    assert summary.success, summary.fault
    tuck = [w for w in ex.plan.path if w.primitive == "tuck"]
    assert max(w.opening_mm for w in tuck) - min(w.opening_mm for w in tuck) > 0.5
    segs = [m for m in sink.topic("/executive/segment") if m["primitive"] == "tuck"]
    assert len(segs) >= 2  # more than one chunk
    t_tuck = next(m["t_s"] for m in sink.topic("/executive/state") if m["to"] == "tuck")
    t_rel = next(m["t_s"] for m in sink.topic("/executive/state") if m["to"] == "release")
    grips = [
        (t, a["width_mm"])
        for (d, c, t), (_, _, a) in zip(cell.call_times, cell.calls, strict=True)
        if (d, c) == ("gripper", "move") and t_tuck <= t < t_rel
    ]
    assert len(grips) == len(segs)
    assert grips[-1][1] == pytest.approx(tuck[-1].opening_mm, abs=1e-6)
