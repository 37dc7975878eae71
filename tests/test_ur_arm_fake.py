"""The Arm against the fake controller over loopback TCP: the control program uploaded and run
by the fake's interpreter, every mailbox command, the watchdog, protective stop and recovery
through the dashboard, e-stop, reconnect, malformed packages, script errors, limits, probe."""

from __future__ import annotations

import argparse
import asyncio
import json
import time
from collections.abc import AsyncIterator

import numpy as np
import pytest

from sdi_hw.config.ur import URConfig
from sdi_hw.drivers.ur import mailbox as mb
from sdi_hw.drivers.ur import probe, stopping
from sdi_hw.drivers.ur.arm import Arm
from sdi_hw.drivers.ur.errors import (
    CommandPreempted,
    EmergencyStop,
    IllegalRequest,
    InputInUse,
    LinkLost,
    ProgramStopped,
    ProtectiveStop,
    ProtocolError,
    ScriptError,
    ScriptRefused,
    VariableNotFound,
    WatchdogTripped,
)
from sdi_hw.drivers.ur.rtde.client import RTDEClient
from sdi_hw.drivers.ur.safety import SafetyEventKind
from sdi_hw.errors import GuardNotTripped
from sdi_hw.fakes.ur.controller import FakeURController

WAIT = 10.0  # generous: the other core may be busy


def config_for(ports: dict[str, int], **kw) -> URConfig:
    # The arm and the fake share one event loop here: a 0.1 s stall of this process (a loaded
    # CI host) silences the heartbeat and runs the controller's backlog in one go, and the
    # watchdog (rightly) stops a move that a test meant to stop otherwise. 0.5 s keeps those
    # tests about what they test; the watchdog's own test reads the value from the config.
    kw.setdefault("watchdog_s", 0.5)
    return URConfig(
        rtde_port=ports["rtde"],
        primary_port=ports["primary"],
        secondary_port=ports["secondary"],
        realtime_port=ports["realtime"],
        dashboard_port=ports["dashboard"],
        unlock_delay_s=0.2,
        **kw,
    )


@pytest.fixture
async def ctrl() -> AsyncIterator[FakeURController]:
    c = FakeURController(version="5.x", unlock_delay_s=0.2)
    await c.start()
    try:
        yield c
    finally:
        await c.stop()


@pytest.fixture
async def arm(ctrl: FakeURController) -> AsyncIterator[Arm]:
    a = Arm(config_for(ctrl.ports))
    await a.connect()
    try:
        yield a
    finally:
        await a.close()


def _commands_sent(ctrl: FakeURController, since: float) -> list:
    return [
        e
        for e in ctrl.log.find("rtde_input", since)
        if mb.COMMAND_INPUTS[0] in e.detail.get("names", [])
    ]


async def test_connect_uploads_program_and_reads_state(ctrl: FakeURController, arm: Arm) -> None:
    assert ctrl.log.find("program_started")
    assert [e.kind for e in ctrl.log.find("script_received")]
    s = arm.state()
    assert arm.robot_mode() == "RUNNING"
    assert arm.safety_mode() == "NORMAL"
    assert arm.runtime_state() == "PLAYING"
    assert s.tcp_pose.shape == (6,) and s.joints.shape == (6,)
    assert str(arm.rtde.controller_version).startswith("5.")
    assert arm.rtde.frequency_hz == 500.0
    await arm.idle()


async def test_move_l_and_move_j(arm: Arm) -> None:
    start = arm.tcp_pose()
    target = start.copy()
    target[2] -= 0.03
    end = await arm.move_l(target, speed_m_s=0.1, accel_m_s2=1.0, timeout_s=WAIT)
    assert np.allclose(end.tcp_pose[:3], target[:3], atol=1e-3)
    q0 = arm.joints()
    q = q0.copy()
    q[0] += 0.05
    end = await arm.move_j(q, speed_rad_s=0.5, accel_rad_s2=1.0, timeout_s=WAIT)
    assert np.allclose(end.joints, q, atol=1e-3)


async def test_speed_l_stops_after_its_time(ctrl: FakeURController, arm: Arm) -> None:
    z0 = arm.tcp_pose()[2]
    seq = await arm.speed_l([0, 0, -0.05, 0, 0, 0], accel_m_s2=0.5, time_s=0.3)
    st = await arm.wait_done(seq, WAIT)
    assert st.tcp_pose[2] < z0 - 0.005
    assert np.linalg.norm(arm.tcp_speed()[:3]) < 1e-3


async def test_stop_preempts_a_move(ctrl: FakeURController, arm: Arm) -> None:
    target = arm.tcp_pose()
    target[2] -= 0.1
    move = asyncio.create_task(arm.move_l(target, speed_m_s=0.1, timeout_s=WAIT))
    await ctrl.log.wait_for("motion_start", time.monotonic() - 1, timeout=WAIT)
    t0 = time.monotonic()
    await arm.stop()
    ev = await ctrl.log.wait_for("decel_start", t0, timeout=WAIT)
    assert ev.detail["cause"] == "stopl"
    with pytest.raises(CommandPreempted):
        await move
    assert np.linalg.norm(arm.tcp_speed()[:3]) < 1e-3


async def test_stop_joint_space(ctrl: FakeURController, arm: Arm) -> None:
    seq = await arm.speed_l([0.05, 0, 0, 0, 0, 0], time_s=2.0)
    await arm.rtde.wait_for(lambda s: abs(s["actual_TCP_speed"][0]) > 0.01, WAIT)
    t0 = time.monotonic()
    await arm.stop(joint_space=True, decel_rad_s2=2.0)
    ev = await ctrl.log.wait_for("decel_start", t0, timeout=WAIT)
    assert ev.detail["cause"] == "stopj"
    with pytest.raises(CommandPreempted):
        await arm.wait_done(seq, 1.0)


async def test_servo_path(ctrl: FakeURController, arm: Arm) -> None:
    start = arm.tcp_pose()
    path = [start + np.array([0.0, 0.0, -0.0001 * (i + 1), 0, 0, 0]) for i in range(100)]
    t0 = time.monotonic()
    end = await arm.servo_path(path)
    kinds = [e.detail.get("kind") for e in ctrl.log.find("motion_start", t0)]
    assert "servoj" in kinds
    assert end.tcp_pose[2] < start[2] - 0.005


async def test_servo_follow_streams_poses_decided_as_it_goes(
    ctrl: FakeURController, arm: Arm
) -> None:
    start = arm.tcp_pose()
    asked = 0

    def next_pose() -> np.ndarray | None:
        nonlocal asked
        asked += 1
        if asked > 100:
            return None
        return start + np.array([0.0, 0.0, -0.0001 * asked, 0, 0, 0])

    end = await arm.servo_follow(next_pose, 5.0)
    assert asked == 101
    assert end.tcp_pose[2] < start[2] - 0.005


async def test_servo_follow_refuses_a_pose_too_far_and_stops_the_arm(
    ctrl: FakeURController, arm: Arm
) -> None:
    """A pose beyond the TCP speed limit from the one before: ``IllegalRequest`` naming it,
    and a stop on the wire (the poses before it were sent)."""
    start = arm.tcp_pose()
    poses = [start + np.array([0.0, 0.0, -0.0001 * i, 0, 0, 0]) for i in range(1, 20)]
    poses.append(poses[-1] + np.array([0.05, 0, 0, 0, 0, 0]))  # 50 mm in one period
    it = iter(poses)
    t0 = time.monotonic()
    with pytest.raises(IllegalRequest, match="from the previous one"):
        await arm.servo_follow(lambda: next(it, None), 5.0)
    ev = await ctrl.log.wait_for("decel_start", t0, timeout=WAIT)
    assert ev.detail["cause"] == "stopl"


async def test_set_tcp_and_payload(ctrl: FakeURController, arm: Arm) -> None:
    await arm.set_tcp([0, 0, 0.25, 0, 0, 0])
    await arm.rtde.wait_for(lambda s: True, WAIT)
    assert np.allclose(ctrl.tcp_offset, [0, 0, 0.25, 0, 0, 0])
    await arm.set_payload(2.0, [0, 0, 0.05])
    assert ctrl.payload_kg == pytest.approx(2.0)


async def test_move_until_trips_on_a_sample(ctrl: FakeURController, arm: Arm) -> None:
    queue: asyncio.Queue[float] = asyncio.Queue()

    async def samples() -> AsyncIterator[float]:
        while True:
            yield await queue.get()

    async def feed() -> None:
        await arm.rtde.wait_for(lambda s: abs(s["actual_TCP_speed"][2]) > 0.002, WAIT)
        for f in (1.0, 2.0, 3.0, 25.0):
            await queue.put(f)

    feeder = asyncio.create_task(feed())
    t0 = time.monotonic()
    # slow, as the paper's contact moves are: 0.1 m at 4 mm/s is 25 s, longer than
    # limits.max_speedl_time_s, which bounds speed_l but not a guarded move (its distance does)
    result = await arm.move_until([0, 0, -1], 0.004, samples(), lambda f: f > 20.0)
    await feeder
    assert result.sample == 25.0
    ev = await ctrl.log.wait_for("decel_start", t0, timeout=WAIT)
    assert ev.detail["cause"] == "stopl"
    assert ev.t >= result.tripped_at - 0.001
    assert np.linalg.norm(arm.tcp_speed()[:3]) < 1e-3


async def test_move_until_not_tripped(arm: Arm) -> None:
    async def never() -> AsyncIterator[float]:
        while True:
            await asyncio.sleep(0.01)
            yield 0.0

    z0 = arm.tcp_pose()[2]
    with pytest.raises(GuardNotTripped):
        await arm.move_until([0, 0, -1], 0.1, never(), lambda f: f > 1, max_distance_m=0.01)
    assert arm.tcp_pose()[2] < z0 - 0.005


@pytest.mark.parametrize("slider", [1.0, 0.5])
async def test_move_until_not_tripped_covers_its_distance_whatever_the_slider(
    ctrl: FakeURController, arm: Arm, slider: float
) -> None:
    # The pendant's slider at 50 % halves the speedl's speed: the guard still searches its
    # whole distance (the speedl's time stretches), and no further.
    async def never() -> AsyncIterator[float]:
        while True:
            await asyncio.sleep(0.01)
            yield 0.0

    ctrl.faults.speed_slider(slider)
    await arm.rtde.wait_for(lambda s: s["speed_scaling"] == slider, WAIT)
    z0 = arm.tcp_pose()[2]
    with pytest.raises(GuardNotTripped):
        await arm.move_until([0, 0, -1], 0.05, never(), lambda f: f > 1, max_distance_m=0.02)
    assert z0 - arm.tcp_pose()[2] == pytest.approx(0.02, abs=0.002)


async def test_watchdog_stops_the_arm_when_the_client_goes_quiet(
    ctrl: FakeURController, arm: Arm
) -> None:
    seq = await arm.speed_l([0, 0.05, 0, 0, 0, 0], time_s=5.0)
    await arm.rtde.wait_for(lambda s: abs(s["actual_TCP_speed"][1]) > 0.01, WAIT)
    assert arm.program.heartbeat_task is not None
    # the client stalls: no more heartbeats, the RTDE link stays up
    arm.program.heartbeat_task.cancel()
    t0 = time.monotonic()
    with pytest.raises(WatchdogTripped):
        await arm.wait_done(seq, WAIT)
    ev = await ctrl.log.wait_for("decel_start", t0 - 1, timeout=WAIT)
    beats = [
        e
        for e in ctrl.log.find("rtde_input", t0 - 1)
        if mb.HEARTBEAT_INPUTS[0] in e.detail["names"] and e.timestamp <= ev.timestamp
    ]
    # The stop began within the watchdog period of the last heartbeat, counted in controller
    # cycles actually run (the fake skips cycles when this machine is loaded; a real
    # controller never does, so cycles run = controller time there).
    ran = [c for c in ctrl.log.cycles if beats[-1].timestamp < c.timestamp <= ev.timestamp]
    assert len(ran) * arm.cycle_s <= arm.config.watchdog_s + 3 * arm.cycle_s
    assert arm.state().runtime_state == 2  # only the motion stopped, the program runs on
    assert int(arm.rtde.latest[mb.TRIPS]) >= 1


async def test_a_stop_with_rtde_down_goes_over_the_secondary_interface(
    ctrl: FakeURController, arm: Arm
) -> None:
    await arm.speed_l([0, 0.05, 0, 0, 0, 0], time_s=5.0)
    await arm.rtde.wait_for(lambda s: abs(s["actual_TCP_speed"][1]) > 0.01, WAIT)
    t0 = time.monotonic()
    ctrl.faults.drop("rtde")
    async with asyncio.timeout(WAIT):
        await arm.rtde.disconnected.wait()
    with pytest.raises(LinkLost):  # the mailbox cannot carry it: the secondary stop did
        arm.stop_now()
    ev = await ctrl.log.wait_for("decel_start", t0, timeout=WAIT)
    assert ev.detail["cause"] in ("program_stopped", "stopl")  # replaced, or its stopl
    assert ev.timestamp < t0 + arm.config.watchdog_s  # not the heartbeat watchdog's stop
    assert [e.detail["name"] for e in ctrl.log.find("program_started", t0)] == ["sdi_stop"]


async def test_a_stop_with_rtde_quiet_goes_both_ways_and_a_retry_restarts_the_program(
    ctrl: FakeURController, arm: Arm
) -> None:
    await arm.speed_l([0, 0.05, 0, 0, 0, 0], time_s=5.0)
    await arm.rtde.wait_for(lambda s: abs(s["actual_TCP_speed"][1]) > 0.01, WAIT)
    assert not await arm.restart_program_if_stopped()  # running: nothing to do
    t0 = time.monotonic()
    ctrl.faults.stall("rtde", 0.6)  # no states for 0.6 s (below the silence timeout)
    await asyncio.sleep(1.5 * stopping.QUIET_S)  # time itself is the condition: no state comes
    assert arm.rtde.age_s() > stopping.QUIET_S
    arm.stop_now()  # RTDE took it too, but cannot be trusted to: the secondary stop went out
    ev = await ctrl.log.wait_for("decel_start", t0, timeout=WAIT)
    assert ev.detail["cause"] in ("program_stopped", "stopl")
    assert [e.detail["name"] for e in ctrl.log.find("program_started", t0)] == ["sdi_stop"]
    await arm.rtde.wait_for(lambda s: s.integer("runtime_state") != 2, WAIT)  # replaced
    assert await arm.restart_program_if_stopped()
    await arm.idle()  # the mailbox works again, under a new session
    assert ctrl.log.find("program_started", t0)[-1].detail["name"] == "sdi_control"


async def test_protective_stop_and_recovery(ctrl: FakeURController, arm: Arm) -> None:
    target = arm.tcp_pose()
    target[2] -= 0.1
    reason_seen = asyncio.Event()
    # after the arm's own listener: by the time this one runs, the reason is kept
    arm.secondary.listeners.append(lambda _: arm.safety.stop_reason and reason_seen.set())
    move = asyncio.create_task(arm.move_l(target, speed_m_s=0.1, timeout_s=WAIT))
    await ctrl.log.wait_for("motion_start", time.monotonic() - 1, timeout=WAIT)
    ctrl.faults.protective_stop()
    with pytest.raises(ProtectiveStop):
        await move
    async with asyncio.timeout(WAIT):
        ev = await arm.events.get()
    assert ev.kind is SafetyEventKind.PROTECTIVE_STOP
    assert arm.protective_stopped.is_set()
    # The stop's error says what the controller said of it (its ERROR_CODE on the secondary
    # interface, which may come a little after the RTDE state that showed the stop).
    async with asyncio.timeout(WAIT):
        await reason_seen.wait()
    with pytest.raises(
        ProtectiveStop, match=r"protective stop \(C153A0: Protective stop: injected\)"
    ):
        await arm.idle()
    await arm.recover()
    assert arm.safety_mode() == "NORMAL" and arm.runtime_state() == "PLAYING"
    assert not arm.protective_stopped.is_set() and arm.safety.stop_reason == ""
    await arm.idle()
    back = arm.tcp_pose()
    back[2] += 0.01
    await arm.move_l(back, timeout_s=WAIT)


async def test_emergency_stop_event(ctrl: FakeURController, arm: Arm) -> None:
    ctrl.faults.estop()
    async with asyncio.timeout(WAIT):
        await arm.emergency_stopped.wait()
    with pytest.raises(EmergencyStop):
        await arm.idle()
    with pytest.raises(EmergencyStop):
        await arm.recover()


async def test_reconnect_after_dropped_rtde(ctrl: FakeURController, arm: Arm) -> None:
    arm.rtde.handshaken.clear()
    t0 = time.monotonic()
    ctrl.faults.drop("rtde")
    async with asyncio.timeout(WAIT):
        await arm.rtde.handshaken.wait()
    assert arm.rtde.stats.connections == 2
    assert len(ctrl.log.find("rtde_connect", t0)) >= 1
    await arm.rtde.wait_for(lambda s: True, WAIT)
    await arm.idle()  # the mailbox works on the new connection


async def test_malformed_package_then_reconnect(ctrl: FakeURController, arm: Arm) -> None:
    arm.rtde.handshaken.clear()
    ctrl.faults.corrupt_next("rtde")
    async with asyncio.timeout(WAIT):
        await arm.rtde.handshaken.wait()
    assert any(isinstance(e, ProtocolError) for e in arm.rtde.stats.errors)
    await arm.idle()


async def test_script_compile_error_is_reported(
    ctrl: FakeURController, arm: Arm, monkeypatch: pytest.MonkeyPatch
) -> None:
    broken = "def sdi_control():\n  no_such_function(1)\nend\n"
    monkeypatch.setattr(arm, "program_text", lambda session: broken)
    with pytest.raises(ScriptError, match="no_such_function"):
        await arm.upload_program()


async def test_script_refused(ctrl: FakeURController, arm: Arm) -> None:
    ctrl.faults.reject_next_script()
    with pytest.raises(ScriptRefused, match="C210"):
        await arm.upload_program()


async def test_limits_refuse_before_sending(ctrl: FakeURController, arm: Arm) -> None:
    p = arm.tcp_pose()
    t0 = time.monotonic()
    far = p.copy()
    far[0] = 5.0
    bad_calls = [
        arm.move_l(far),
        arm.move_l(p, speed_m_s=10.0),
        arm.move_l(p, accel_m_s2=100.0),
        arm.move_l([np.nan] * 6),
        arm.move_j(arm.joints(), speed_rad_s=5.0),
        arm.move_j([7.0, 0, 0, 0, 0, 0]),
        arm.speed_l([0.5, 0, 0, 0, 0, 0], time_s=0.1),
        arm.speed_l([0, 0, -0.1, 0, 0, 0], time_s=9.0),  # would leave the workspace (z < -0.2)
        arm.speed_l([0.01, 0, 0, 0, 0, 0], time_s=100.0),
        arm.servo_path([far]),
        arm.move_until([0, 0, 0], 0.01, _empty(), bool),
        arm.move_until([0, 0, -1], 1.0, _empty(), bool),
        arm.set_payload(50.0, [0, 0, 0]),
        arm.stop(1.0, joint_space=True),  # m/s² for a joint-space stop
        arm.stop(decel_rad_s2=1.0),  # rad/s² for a linear stop
    ]
    for call in bad_calls:
        with pytest.raises(IllegalRequest):
            await call
    # a wrongly written package would be applied within a cycle or two: look a few states later
    n = arm.rtde.stats.packages
    await arm.rtde.wait_for(lambda s: arm.rtde.stats.packages >= n + 5, WAIT)
    assert _commands_sent(ctrl, t0) == []


async def _empty() -> AsyncIterator[float]:
    return
    yield 0.0


async def test_probe_prints_one_json_object(
    ctrl: FakeURController, capsys: pytest.CaptureFixture[str]
) -> None:
    ports = ctrl.ports
    args = argparse.Namespace(
        host="127.0.0.1",
        rtde_port=ports["rtde"],
        primary_port=ports["primary"],
        secondary_port=ports["secondary"],
        dashboard_port=ports["dashboard"],
        frequency=125.0,
        timeout=5.0,
        no_dashboard=False,
        json=True,
    )
    result = await probe.probe(args)
    probe.emit_json(result)
    line = capsys.readouterr().out.strip()
    obj = json.loads(line)
    assert obj["controller_version"].startswith("5.11")
    assert obj["robot_mode"] == "RUNNING" and obj["safety_mode"] == "NORMAL"
    assert obj["runtime_state"] in ("STOPPED", "PLAYING")
    assert len(obj["tcp_pose"]) == 6 and len(obj["joints"]) == 6
    assert obj["dashboard_robot_mode"] == "RUNNING"


async def test_secondary_and_dashboard_links_come_back(ctrl: FakeURController, arm: Arm) -> None:
    ctrl.faults.drop("secondary")
    async with asyncio.timeout(WAIT):
        await arm.secondary.closed.wait()
    await arm.upload_program()  # reconnects the secondary interface first
    assert arm.secondary.version is not None
    ctrl.faults.drop("dashboard")
    with pytest.raises(LinkLost):
        await arm.dashboard.robot_mode()
    assert not arm.dashboard.connected
    ctrl.faults.protective_stop()
    async with asyncio.timeout(WAIT):
        await arm.protective_stopped.wait()
    await arm.recover()  # reconnects the dashboard, unlocks, re-uploads
    await arm.idle()


async def test_runtime_exception_surfaces_as_script_error(ctrl: FakeURController, arm: Arm) -> None:
    # inside the workspace box but beyond the UR10's reach: the controller's IK fails
    p = arm.tcp_pose()
    p[:3] = [1.25, 1.25, 0.5]
    with pytest.raises(ScriptError, match="inverse kinematics") as info:
        await arm.move_l(p, timeout_s=WAIT)
    assert info.value.line > 0
    await arm.rtde.wait_for(lambda s: s["runtime_state"] != 2, WAIT)
    with pytest.raises(ProgramStopped):
        await arm.idle()
    await arm.upload_program()
    await arm.idle()


async def test_cb3_controller_at_125_hz() -> None:
    ctrl = FakeURController(version="3.x", unlock_delay_s=0.2)
    ports = await ctrl.start()
    try:
        async with Arm(config_for(ports, watchdog_s=0.1)) as arm:
            assert arm.rtde.frequency_hz == 125.0
            assert arm.cycle_s == pytest.approx(0.008)
            assert "global watchdog_cycles = 12\n" in arm.program_text(1)
            target = arm.tcp_pose()
            target[2] -= 0.01
            end = await arm.move_l(target, timeout_s=WAIT)
            assert np.allclose(end.tcp_pose[:3], target[:3], atol=1e-3)
            seq = await arm.speed_l([0, 0, 0.02, 0, 0, 0], time_s=2.0)
            await arm.rtde.wait_for(lambda s: abs(s["actual_TCP_speed"][2]) > 0.005, WAIT)
            arm.program.heartbeat_task.cancel()  # type: ignore[union-attr]
            with pytest.raises(WatchdogTripped):
                await arm.wait_done(seq, WAIT)
    finally:
        await ctrl.stop()


async def test_in_use_and_not_found_from_the_fake(ctrl: FakeURController, arm: Arm) -> None:
    second = Arm(config_for(ctrl.ports))
    with pytest.raises(InputInUse, match="input_int_register_24"):
        await second.connect()  # the first arm owns the mailbox registers
    assert not second.rtde.is_streaming
    bogus = RTDEClient("127.0.0.1", ctrl.ports["rtde"], outputs=["timestamp", "actual_TCP_posture"])
    with pytest.raises(VariableNotFound, match="actual_TCP_posture"):
        await bogus.connect()
    await bogus.close()
    await arm.idle()  # the first arm is unaffected
