"""ur_rtde's RTDEControlInterface against the fake: its own uploaded control program, run by
our interpreter unmodified (issue 17).

ur_rtde dials fixed ports (30004, 30003, 29999), so each fake serves the standard ports on a
loopback address of its own (127.0.0.N). The client runs in a child process
(``ur_rtde_control_child.py``): its calls block holding the GIL.
"""

from __future__ import annotations

import asyncio
import json
import socket
import sys
from pathlib import Path

import numpy as np
import pytest
from test_fake_ur_helpers import run_child

from sdi_hw.drivers.ur.kinematics import arm_model, tcp_pose
from sdi_hw.fakes.ur.cli import STANDARD
from sdi_hw.fakes.ur.controller import FakeURController

pytest.importorskip("rtde_control")

ROOT = Path(__file__).resolve().parents[1]
CHILD = (Path(__file__).parent / "ur_rtde_control_child.py").read_text()
#: Connect + moves + a 10 s servo stream + force mode, on a loaded 2-core machine.
FULL_RUN_TIMEOUT_S = 120.0
SIM_START_TIMEOUT_S = 60.0


def free_loopback() -> str:
    """A 127.0.0.N whose five standard UR ports are all free."""
    for n in range(171, 250):
        host = f"127.0.0.{n}"
        socks = []
        try:
            for port in STANDARD.values():
                s = socket.socket()
                socks.append(s)
                s.bind((host, port))
            return host
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    pytest.skip("no loopback address with the UR ports free")


def _pose_error(a: list[float], b: list[float]) -> tuple[float, float]:
    from scipy.spatial.transform import Rotation

    dp = float(np.linalg.norm(np.subtract(a[:3], b[:3])))
    ra, rb = Rotation.from_rotvec(a[3:]), Rotation.from_rotvec(b[3:])
    return dp, float((ra.inv() * rb).magnitude())


def check_moves_and_ik(got: dict, model: str) -> None:
    assert got["connected"] and got["running"]
    assert got["movel_ok"] and got["movej_ok"]
    dp, dr = _pose_error(got["movel_reached"], got["movel_target"])
    assert dp < 1e-4 and dr < 0.01
    assert np.max(np.abs(np.subtract(got["movej_reached"], got["movej_target"]))) < 0.01
    # the IK's joints through the driver's own forward kinematics give back the pose
    back = tcp_pose(got["ik_q"], [0.0] * 6, arm_model(model))
    dp, dr = _pose_error(list(back), got["ik_pose"])
    assert dp < 1e-6 and dr < 1e-6
    assert got["running_before_disconnect"] is True
    assert got["connected_after"] is False


async def test_rtde_control_interface_runs_its_program_on_the_fake() -> None:
    host = free_loopback()
    ctrl = FakeURController(host=host, ports=dict(STANDARD), unlock_delay_s=0.2)
    await ctrl.start()
    try:
        got = await run_child(CHILD, host, "all", timeout_s=FULL_RUN_TIMEOUT_S)
    finally:
        await ctrl.stop()
    check_moves_and_ik(got, ctrl.model.name)
    assert got["speedl_ok"] and got["speedstop_ok"]
    assert got["speedl_speed"][2] == pytest.approx(0.02, abs=1e-3)
    assert abs(got["after_speedstop_speed"][2]) < 1e-3
    servo = got["servo"]
    assert servo["sent"] == servo["of"]
    dp, _ = _pose_error(servo["reached"], servo["target"])
    assert dp < 1e-3
    assert got["stopl_ok"] and got["steady_after_stopl"]
    assert got["zero_ok"] and got["forcemode_ok"] and got["forcemodestop_ok"]
    # pushing down with 10 N and nothing below: the arm gave way downwards
    assert got["forcemode_moved_z"] < -1e-3
    kinds = [e.kind for e in ctrl.log.rare]
    assert "protective_stop" not in kinds and "runtime_exception" not in kinds
    started = [e.detail["name"] for e in ctrl.log.rare if e.kind == "program_started"]
    assert started == ["rtde_control"]


@pytest.mark.slow
async def test_rtde_control_interface_on_the_simulated_cell() -> None:
    host = free_loopback()
    proc = await asyncio.create_subprocess_exec(
        sys.executable,
        "-m",
        "sdi_hw.cli.main",
        "sim",
        "--host",
        host,
        "--json",
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.DEVNULL,
        cwd=ROOT,
    )
    try:
        assert proc.stdout is not None
        line = await asyncio.wait_for(proc.stdout.readline(), SIM_START_TIMEOUT_S)
        endpoints = json.loads(line)
        assert endpoints["ur"]["rtde"] == 30004
        got = await run_child(CHILD, host, "short", timeout_s=FULL_RUN_TIMEOUT_S)
    finally:
        proc.terminate()
        await asyncio.wait_for(proc.wait(), SIM_START_TIMEOUT_S)
    check_moves_and_ik(got, "UR10e")


HOLD_CHILD = """
import sys, rtde_control
c = rtde_control.RTDEControlInterface(
    sys.argv[1], 500.0,
    rtde_control.RTDEControlInterface.FLAGS_DEFAULT
    | rtde_control.RTDEControlInterface.FLAG_UPPER_RANGE_REGISTERS,
)
print("ready", c.isProgramRunning(), flush=True)
sys.stdin.readline()
c.stopScript()
c.disconnect()
"""


async def test_our_driver_refuses_registers_ur_rtde_holds() -> None:
    # ur_rtde on the upper register range (offset 24) holds input_int_register_24 ..., the
    # mailbox's own registers: the fake answers IN_USE and our Arm refuses to start.
    from sdi_hw.config.ur import URConfig
    from sdi_hw.drivers.ur.arm import Arm
    from sdi_hw.drivers.ur.errors import InputInUse

    host = free_loopback()
    ctrl = FakeURController(host=host, ports=dict(STANDARD), unlock_delay_s=0.2)
    await ctrl.start()
    proc = await asyncio.create_subprocess_exec(
        sys.executable,
        "-c",
        HOLD_CHILD,
        host,
        stdin=asyncio.subprocess.PIPE,
        stdout=asyncio.subprocess.PIPE,
    )
    try:
        assert proc.stdout is not None and proc.stdin is not None
        line = await asyncio.wait_for(proc.stdout.readline(), FULL_RUN_TIMEOUT_S)
        assert line.split() == [b"ready", b"True"]
        arm = Arm(URConfig(host=host, unlock_delay_s=0.2))
        with pytest.raises(InputInUse, match="input_int_register_24"):
            await arm.connect()
        await arm.close()
        assert ctrl.program_name == "rtde_control"  # ur_rtde's program runs on
        proc.stdin.write(b"\n")
        await proc.stdin.drain()
        await asyncio.wait_for(proc.wait(), FULL_RUN_TIMEOUT_S)
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()
        await ctrl.stop()


async def test_ur_rtde_replacing_our_program_leaves_our_commands_unanswered() -> None:
    # ur_rtde on its default registers takes none of ours, but its upload replaces our
    # program: nothing answers the driver's mailbox any more. (The driver does not yet notice
    # the replacement itself: ur_rtde's program leaves our session register as it was.)
    from sdi_hw.config.ur import URConfig
    from sdi_hw.drivers.ur.arm import Arm
    from sdi_hw.drivers.ur.errors import CommandTimeout

    host = free_loopback()
    ctrl = FakeURController(host=host, ports=dict(STANDARD), unlock_delay_s=0.2)
    await ctrl.start()
    arm = Arm(URConfig(host=host, unlock_delay_s=0.2, watchdog_s=0.5))
    proc = None
    try:
        await arm.connect()
        await arm.idle()
        proc = await asyncio.create_subprocess_exec(
            sys.executable,
            "-c",
            HOLD_CHILD.replace(
                "\n    | rtde_control.RTDEControlInterface.FLAG_UPPER_RANGE_REGISTERS", ""
            ),
            host,
            stdin=asyncio.subprocess.PIPE,
            stdout=asyncio.subprocess.PIPE,
        )
        assert proc.stdout is not None and proc.stdin is not None
        line = await asyncio.wait_for(proc.stdout.readline(), FULL_RUN_TIMEOUT_S)
        assert line.split() == [b"ready", b"True"]
        assert ctrl.program_name == "rtde_control"
        # (parsing ur_rtde's 42 kB program stalls the fake's loop for a while: our RTDE link
        # may have gone quiet and reconnected meanwhile)
        async with asyncio.timeout(FULL_RUN_TIMEOUT_S):
            while not arm.rtde.is_streaming:  # noqa: ASYNC110 - the client has no event for it
                await asyncio.sleep(0.05)
        # our program no longer answers: the command times out (and the driver sends a stop)
        with pytest.raises(CommandTimeout):
            await arm.idle()
        proc.stdin.write(b"\n")
        await proc.stdin.drain()
        await asyncio.wait_for(proc.wait(), FULL_RUN_TIMEOUT_S)
    finally:
        if proc is not None and proc.returncode is None:
            proc.kill()
            await proc.wait()
        await arm.close()
        await ctrl.stop()
