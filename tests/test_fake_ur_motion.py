"""Motion and safety of the fake arm: profiles honour a and v, stops, protective stop, e-stop,
watchdog, recovery through the dashboard, kinematics."""

from __future__ import annotations

import asyncio
import struct
import time

import numpy as np
import pytest
from test_fake_ur_helpers import WAIT, RawRTDE, running, send_script

from sdi_hw.fakes.ur.errors import IKError
from sdi_hw.fakes.ur.kinematics import for_model
from sdi_hw.fakes.ur.motion import Trapezoid
from sdi_hw.fakes.world.kinematic import KinematicWorld

#: The CB3 UR10's kinematics: its zero pose is checked against the published DH offsets.
kinematics = for_model("UR10")


class PushWorld(KinematicWorld):
    """The simple world plus a force a test can push on the wrist (sensor frame)."""

    def __init__(self) -> None:
        super().__init__()
        self.extra = np.zeros(6)

    def wrist_wrench(self):
        return super().wrist_wrench() + self.extra


def test_forward_inverse_round_trip_and_nearest_solution():
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.uniform(-3.0, 3.0, 6)
        t = kinematics.forward(q)
        assert np.allclose(kinematics.inverse(t, q), q, atol=1e-6)
        assert len(kinematics.inverse_all(t)) >= 2
        # a small step (as a movel takes each cycle) lands on the nearest solution
        t2 = kinematics.forward(q + 0.02)
        q2 = kinematics.inverse(t2, q)
        assert np.allclose(kinematics.forward(q2), t2, atol=1e-6)
        assert np.max(np.abs(q2 - q)) <= 0.02 + 1e-9
    # the UR10 zero pose: arm stretched along −x, flange at the published DH offsets
    t0 = kinematics.forward(np.zeros(6))
    assert t0[:3, 3] == pytest.approx([-0.612 - 0.5723, -(0.163941 + 0.0922), 0.1273 - 0.1157])
    with pytest.raises(IKError):
        kinematics.inverse(
            np.diag([1.0, 1, 1, 1]) + np.array([[0, 0, 0, 5.0]] + [[0] * 4] * 3), np.zeros(6)
        )


def test_trapezoid_profile():
    p = Trapezoid(1.0, v=0.5, a=1.0)
    assert p.duration == pytest.approx(2.5)
    assert p.at(0.5) == pytest.approx((0.125, 0.5))
    assert p.at(10.0) == (1.0, 0.0)
    tri = Trapezoid(0.1, v=1.0, a=1.0)  # too short to reach v
    assert tri.v == pytest.approx(np.sqrt(0.1)) and tri.duration == pytest.approx(2 * np.sqrt(0.1))


def _cycles_between(ctrl, t0, t1):
    return [c for c in ctrl.log.cycles if t0 <= c.t <= t1]


async def test_movej_honours_a_and_v_and_reaches_the_target():
    async with running() as ctrl:
        q0 = ctrl.q.copy()
        goal = q0 + np.array([0.3, -0.2, 0.1, 0, 0, 0])
        t0 = time.monotonic()
        qs = ", ".join(f"{x:.6f}" for x in goal)
        await send_script(ctrl.ports["primary"], f"def mj():\n  movej([{qs}], a=3.0, v=0.6)\nend\n")
        start = await ctrl.log.wait_for("motion_start", t0, WAIT, kind="movej")
        end = await ctrl.log.wait_for("motion_end", t0, WAIT, kind="movej")
        assert ctrl.q == pytest.approx(goal, abs=1e-6)
        dur = end.timestamp - start.timestamp
        assert dur == pytest.approx(0.3 / 0.6 + 0.6 / 3.0, abs=0.02)
        cyc = _cycles_between(ctrl, start.t, end.t)
        qd = np.array([c.qd for c in cyc])
        lead = np.abs(qd[:, 0])
        assert lead.max() == pytest.approx(0.6, rel=0.02)
        ts = np.array([c.timestamp for c in cyc])
        acc = np.abs(np.diff(qd[:, 0])) / np.diff(ts)
        regular = np.diff(ts) < 1.5 * ctrl.dt  # skip windows next to cycles a busy CPU skipped
        regular[1:] &= regular[:-1].copy()
        assert acc[regular].max() <= 3.0 * 1.05
        # the joints are synchronised: joint 1 moves at 2/3 of the leading joint's speed
        assert np.abs(qd[:, 1]).max() == pytest.approx(0.4, rel=0.02)


async def test_movel_is_straight_and_honours_v():
    async with running() as ctrl:
        p0 = np.array(ctrl.tcp_pose)
        t0 = time.monotonic()
        await send_script(
            ctrl.ports["primary"],
            "def ml():\n  p0 = get_actual_tcp_pose()\n"
            "  movel(pose_add(p0, p[0.1, 0, -0.05, 0, 0, 0]), a=1.0, v=0.2)\nend\n",
        )
        start = await ctrl.log.wait_for("motion_start", t0, WAIT, kind="movel")
        end = await ctrl.log.wait_for("motion_end", t0, WAIT, kind="movel")
        goal = p0[:3] + np.array([0.1, 0, -0.05])
        assert np.array(ctrl.tcp_pose[:3]) == pytest.approx(goal, abs=1e-6)
        cyc = _cycles_between(ctrl, start.t, end.t)
        pos = np.array([c.tcp_pose[:3] for c in cyc])
        d = (goal - p0[:3]) / np.linalg.norm(goal - p0[:3])
        off = (pos - p0[:3]) - np.outer((pos - p0[:3]) @ d, d)
        assert np.abs(off).max() < 1e-6  # on the line
        speed = np.linalg.norm(np.array([c.tcp_speed[:3] for c in cyc]), axis=1)
        assert speed.max() == pytest.approx(0.2, rel=0.02)
        length = np.linalg.norm(goal - p0[:3])
        assert end.timestamp - start.timestamp == pytest.approx(length / 0.2 + 0.2, abs=0.02)


async def test_speedl_time_limit_then_stopl_deceleration():
    async with running() as ctrl:
        t0 = time.monotonic()
        await send_script(
            ctrl.ports["primary"],
            "def sp():\n  speedl([0, 0, 0.1, 0, 0, 0], 1.0, 0.3)\n  sleep(0.1)\n"
            "  speedl([0.1, 0, 0, 0, 0, 0], 2.0, 0.2)\n  stopl(0.5)\n  sleep(1)\nend\n",
        )
        ev = await ctrl.log.wait_for("decel_start", t0, WAIT)
        assert ev.detail["cause"] == "speed_timeout"  # the first speedl ran out, no new command
        ev = await ctrl.log.wait_for("decel_start", ev.t + 1e-6, WAIT)
        assert ev.detail["cause"] == "stopl"
        rest = await ctrl.log.wait_for("at_rest", ev.t, WAIT)
        # from 0.1 m/s at 0.5 m/s²: at rest after 0.2 s, speed falling linearly
        assert rest.timestamp - ev.timestamp == pytest.approx(0.2, abs=0.01)
        cyc = [c for c in ctrl.log.cycles if ev.timestamp < c.timestamp <= rest.timestamp]
        speed = np.linalg.norm(np.array([c.tcp_speed[:3] for c in cyc]), axis=1)
        assert np.all(np.diff(speed) <= 1e-9)
        assert speed[0] == pytest.approx(0.1, rel=0.05)


async def test_movej_outside_joint_limits_is_a_runtime_error():
    async with running() as ctrl:
        t0 = time.monotonic()
        await send_script(ctrl.ports["primary"], "def bad():\n  movej([7, 0, 0, 0, 0, 0])\nend\n")
        ev = await ctrl.log.wait_for("runtime_exception", t0, WAIT)
        assert "joint limits" in ev.detail["text"]


async def _dash(port: int):
    r, w = await asyncio.open_connection("127.0.0.1", port)
    await asyncio.wait_for(r.readline(), WAIT)

    async def cmd(text: str) -> str:
        w.write((text + "\n").encode())
        return (await asyncio.wait_for(r.readline(), WAIT)).decode().rstrip("\n")

    return cmd, w


async def test_protective_stop_from_world_force_then_recovery_and_resume():
    world = PushWorld()
    async with running(world=world, unlock_delay_s=1.0, force_limit_n=100.0) as ctrl:
        q0 = ctrl.q.copy()
        goal = q0 + np.array([0.4, 0, 0, 0, 0, 0])
        qs = ", ".join(f"{x:.6f}" for x in goal)
        t0 = time.monotonic()
        await send_script(ctrl.ports["primary"], f"def pm():\n  movej([{qs}], a=2, v=0.5)\nend\n")
        await ctrl.log.wait_for("motion_start", t0, WAIT)
        world.extra = np.array([0.0, 0.0, 150.0, 0, 0, 0])
        ps = await ctrl.log.wait_for("protective_stop", t0, WAIT)
        assert ps.detail["reason"] == "force limit"
        dec = await ctrl.log.wait_for("decel_start", t0, WAIT, cause="protective_stop")
        await ctrl.log.wait_for("at_rest", dec.t, WAIT)
        world.extra = np.zeros(6)
        assert ctrl.safety_mode == 3 and ctrl.runtime_state == 4  # paused
        held = ctrl.q.copy()
        cmd, w = await _dash(ctrl.ports["dashboard"])
        assert await cmd("safetystatus") == "Safetystatus: PROTECTIVE_STOP"
        assert (await cmd("unlock protective stop")).startswith("Cannot unlock protective stop")
        assert await cmd("play") == "Failed to execute: play"
        assert np.allclose(ctrl.q, held)  # nothing moves while stopped
        # the controller's own minimum time between a protective stop and its unlock
        await ctrl.wait_until(lambda: time.monotonic() - ctrl.pstop_time > ctrl.unlock_delay_s)
        assert await cmd("close safety popup") == "closing safety popup"
        assert await cmd("unlock protective stop") == "Protective stop releasing"
        assert await cmd("safetystatus") == "Safetystatus: NORMAL"
        assert await cmd("programState") == "PAUSED pm"
        t1 = time.monotonic()
        assert await cmd("play") == "Starting program"
        await ctrl.log.wait_for("motion_end", t1, WAIT, kind="movej")  # the move is resumed
        assert ctrl.q == pytest.approx(goal, abs=1e-6)
        w.close()


async def test_injected_protective_stop_and_e_stop():
    async with running() as ctrl:
        t0 = time.monotonic()
        await send_script(
            ctrl.ports["primary"], "def sp():\n  speedj([0.3, 0, 0, 0, 0, 0], 2.0, 10)\nend\n"
        )
        await ctrl.log.wait_for("motion_start", t0, WAIT)
        ctrl.faults.estop()
        dec = await ctrl.log.wait_for("decel_start", t0, WAIT, cause="estop")
        await ctrl.log.wait_for("program_stopped", t0, WAIT)
        await ctrl.log.wait_for("at_rest", dec.t, WAIT)
        assert ctrl.safety_mode == 7 and ctrl.robot_mode == 3 and ctrl.runtime_state == 1
        cmd, w = await _dash(ctrl.ports["dashboard"])
        assert await cmd("safetystatus") == "Safetystatus: ROBOT_EMERGENCY_STOP"
        assert await cmd("power on") == "Powering on"
        assert await cmd("robotmode") == "Robotmode: POWER_OFF"  # not while e-stopped
        ctrl.faults.release_estop()
        await cmd("power on")
        assert await cmd("robotmode") == "Robotmode: IDLE"
        assert await cmd("brake release") == "Brake releasing"
        assert await cmd("robotmode") == "Robotmode: RUNNING"
        ctrl.faults.protective_stop()
        assert await cmd("safetymode") == "Safetymode: PROTECTIVE_STOP"
        w.close()


async def test_rtde_watchdog_stops_the_program_when_the_client_goes_quiet():
    async with running() as ctrl:
        c = await RawRTDE.connect(ctrl.ports["rtde"])
        await c.handshake(["timestamp"])
        rid = (await c.request("I", b"input_int_register_24"))[0]
        assert await c.request("S") == b"\x01"
        t0 = time.monotonic()
        await send_script(
            ctrl.ports["primary"],
            'def wd():\n  rtde_set_watchdog("input_int_register_24", 4, "stop")\n'
            "  speedj([0.2, 0, 0, 0, 0, 0], 2.0)\n  while True:\n    sync()\n  end\nend\n",
        )
        await ctrl.log.wait_for("program_started", t0, WAIT)
        for i in range(30):  # heartbeats at about 100 Hz keep it alive (250 ms allowed)
            c.send("U", bytes([rid]) + struct.pack(">i", i))
            t_last = time.monotonic()
            await asyncio.sleep(0.01)
        assert ctrl.runtime_state == 2
        ev = await ctrl.log.wait_for("watchdog", t0, WAIT)
        assert ev.t - t_last >= 0.25  # not before 1/(4 Hz) of silence
        await ctrl.log.wait_for("decel_start", t0, WAIT, cause="watchdog")
        await ctrl.log.wait_for("program_stopped", t0, WAIT)
        await c.close()


async def test_speed_slider_slows_trajectories():
    async with running() as ctrl:
        c = await RawRTDE.connect(ctrl.ports["rtde"])
        await c.handshake(["timestamp"])
        rid = (await c.request("I", b"speed_slider_mask,speed_slider_fraction"))[0]
        c.send("U", bytes([rid]) + struct.pack(">Id", 1, 0.5))
        await ctrl.wait_until(lambda: ctrl.speed_fraction == 0.5, WAIT)
        goal = ctrl.q + np.array([0.1, 0, 0, 0, 0, 0])
        qs = ", ".join(f"{x:.6f}" for x in goal)
        t0 = time.monotonic()
        await send_script(ctrl.ports["primary"], f"def mj():\n  movej([{qs}], a=4, v=0.4)\nend\n")
        start = await ctrl.log.wait_for("motion_start", t0, WAIT)
        end = await ctrl.log.wait_for("motion_end", t0, WAIT)
        assert end.timestamp - start.timestamp == pytest.approx(2 * (0.1 / 0.4 + 0.1), abs=0.02)
        await c.close()


async def test_servoj_stream_tracks_register_targets_and_stopj_decelerates():
    async with running() as ctrl:
        c = await RawRTDE.connect(ctrl.ports["rtde"])
        await c.handshake(["timestamp"])
        rid = (await c.request("I", b"input_double_register_24,input_int_register_24"))[0]
        q0 = ctrl.q.copy()
        t0 = time.monotonic()
        # a program that servos joint 0 to the target in a register until told to stop
        await send_script(
            ctrl.ports["primary"],
            "def sv():\n  q = get_actual_joint_positions()\n"
            "  while read_input_integer_register(24) == 0:\n"
            "    q[0] = read_input_float_register(24)\n"
            "    servoj(q, t=0.002, lookahead_time=0.1, gain=300)\n  end\n"
            "  stopj(4.0)\nend\n",
        )
        await ctrl.log.wait_for("program_started", t0, WAIT)
        target = float(q0[0]) + 0.05
        c.send("U", bytes([rid]) + struct.pack(">di", target, 0))
        await ctrl.wait_until(lambda: abs(ctrl.q[0] - target) < 1e-6, WAIT)
        assert ctrl.q[1:] == pytest.approx(q0[1:], abs=1e-9)
        speeds = [abs(r.qd[0]) for r in ctrl.log.cycles if r.t >= t0]
        assert max(speeds) <= float(kinematics.QD_MAX[0]) + 1e-9  # joint speed limit
        c.send("U", bytes([rid]) + struct.pack(">di", target + 0.3, 0))
        await ctrl.wait_until(lambda: abs(ctrl.qd[0]) > 0.5, WAIT)
        t1 = time.monotonic()
        c.send("U", bytes([rid]) + struct.pack(">di", target + 0.3, 1))
        ev = await ctrl.log.wait_for("decel_start", t1, WAIT, cause="stopj")
        rest = await ctrl.log.wait_for("at_rest", ev.t, WAIT)
        v0 = [abs(r.qd[0]) for r in ctrl.log.cycles if r.timestamp < ev.timestamp][-1]
        assert rest.timestamp - ev.timestamp == pytest.approx(v0 / 4.0, abs=0.01)
        await c.close()


async def test_reaching_a_joint_limit_while_moving_is_a_protective_stop():
    async with running() as ctrl:
        ctrl.q[5] = float(kinematics.Q_MAX[5]) - 0.01  # start next to the wrist-3 limit
        t0 = time.monotonic()
        await send_script(
            ctrl.ports["primary"], "def sj():\n  speedj([0, 0, 0, 0, 0, 0.5], 5.0, 5)\nend\n"
        )
        ps = await ctrl.log.wait_for("protective_stop", t0, WAIT)
        assert ps.detail["reason"] == "joint limit"
        await ctrl.log.wait_for("at_rest", t0, WAIT)
        assert ctrl.q[5] == kinematics.Q_MAX[5]  # stopped at the limit, not beyond
        assert not ctrl.qd.any()
        assert ctrl.safety_mode == 3
