"""Dashboard replies and the primary/secondary interface framing of the fake controller."""

from __future__ import annotations

import asyncio
import struct
import time

import numpy as np
import pytest
from test_fake_ur_helpers import WAIT, read_primary, robot_messages, running, send_script


async def _dash(port: int):
    r, w = await asyncio.open_connection("127.0.0.1", port)
    greeting = await asyncio.wait_for(r.readline(), WAIT)

    async def cmd(text: str) -> str:
        w.write((text + "\n").encode())
        return (await asyncio.wait_for(r.readline(), WAIT)).decode().rstrip("\n")

    cmd.reader = r  # type: ignore[attr-defined]
    return greeting, cmd, w


async def test_dashboard_replies():
    async with running() as ctrl:
        greeting, cmd, w = await _dash(ctrl.ports["dashboard"])
        assert greeting == b"Connected: Universal Robots Dashboard Server\n"
        assert await cmd("robotmode") == "Robotmode: RUNNING"
        assert await cmd("power off") == "Powering off"
        assert await cmd("robotmode") == "Robotmode: POWER_OFF"
        assert await cmd("power on") == "Powering on"
        assert await cmd("robotmode") == "Robotmode: IDLE"
        assert await cmd("brake release") == "Brake releasing"
        assert await cmd("ROBOTMODE") == "Robotmode: RUNNING"  # case-insensitive
        assert await cmd("safetystatus") == "Safetystatus: NORMAL"
        assert await cmd("unlock protective stop") == "Protective stop releasing"
        assert await cmd("close safety popup") == "closing safety popup"
        assert await cmd("programState") == "STOPPED <unnamed>"
        assert await cmd("running") == "Program running: false"
        assert await cmd("play") == "Failed to execute: play"
        assert await cmd("PolyscopeVersion") == "URSoftware 5.11.1.108318 (Dec 06 2021)"
        assert await cmd("is in remote control") == "true"
        assert await cmd("get robot model") == "UR10"
        assert await cmd("get serial number") == ctrl.model.serial_number == "20201000001"
        assert await cmd("load /programs/x.urp") == "File not found: /programs/x.urp"
        assert await cmd("frobnicate") == "could not understand: 'frobnicate'"
        t0 = time.monotonic()
        await send_script(
            ctrl.ports["primary"], "def idle():\n  while True:\n    sync()\n  end\nend\n"
        )
        await ctrl.log.wait_for("program_started", t0, WAIT)
        assert await cmd("programState") == "PLAYING idle"
        assert await cmd("running") == "Program running: true"
        assert await cmd("pause") == "Pausing program"
        assert await cmd("programState") == "PAUSED idle"
        assert await cmd("play") == "Starting program"
        assert await cmd("stop") == "Stopped"
        assert await cmd("running") == "Program running: false"
        assert await cmd("quit") == "Disconnected"
        assert await asyncio.wait_for(cmd.reader.read(), WAIT) == b""  # closed after quit
        w.close()


async def test_local_mode_refuses_remote_commands_and_scripts():
    async with running(remote_control=False) as ctrl:
        _, cmd, w = await _dash(ctrl.ports["dashboard"])
        assert await cmd("is in remote control") == "false"
        assert (await cmd("power on")).startswith("Command is not allowed due to safety reasons")
        assert await cmd("robotmode") == "Robotmode: RUNNING"
        w.close()
        r, pw = await asyncio.open_connection("127.0.0.1", ctrl.ports["primary"])
        pw.write(b"def p():\n  sync()\nend\n")
        _, payload = await robot_messages(r, 6)
        code = struct.unpack(">i", payload[:4])[0]
        assert code == 210
        assert not ctrl.log.find("program_started")
        pw.close()


async def test_primary_sends_version_first_then_robot_state():
    async with running() as ctrl:
        r, w = await asyncio.open_connection("127.0.0.1", ctrl.ports["secondary"])
        mtype, body = await read_primary(r)
        assert mtype == 20 and body[9] == 3  # ROBOT_MESSAGE / VERSION
        n = body[10]
        assert body[11 : 11 + n] == b"URControl"
        major, minor, bugfix, build = struct.unpack(">BBii", body[11 + n : 11 + n + 10])
        assert (major, minor, bugfix, build) == (5, 11, 1, 108318)
        mtype, body = await read_primary(r)
        assert mtype == 16
        sub_size, sub_type = struct.unpack(">IB", body[:5])
        assert sub_type == 0  # ROBOT_MODE_DATA
        fields = struct.unpack(">Q???????bBddd", body[5 : 5 + 8 + 7 + 2 + 24])
        assert fields[3] is True and fields[8] == 7  # power on, robot mode RUNNING
        seen = {sub_type}
        off = sub_size
        while off < len(body):
            size, st = struct.unpack(">IB", body[off : off + 5])
            seen.add(st)
            if st == 4:  # CARTESIAN_INFO: the TCP pose
                pose = struct.unpack(">6d", body[off + 5 : off + 53])
                assert pose == pytest.approx(list(ctrl.tcp_pose), abs=1e-6)
            off += size
        assert seen == {0, 1, 4, 5, 6}  # mode, joints, Cartesian, kinematics, configuration
        w.close()


async def test_reject_next_script_and_corrupt_primary_package():
    async with running() as ctrl:
        r, w = await asyncio.open_connection("127.0.0.1", ctrl.ports["primary"])
        await read_primary(r)  # version
        ctrl.faults.reject_next_script()
        w.write(b"def p():\n  sync()\nend\n")
        _, payload = await robot_messages(r, 6)
        assert struct.unpack(">i", payload[:4])[0] == 210
        t0 = time.monotonic()
        w.write(b"def q():\n  sleep(5)\nend\n")  # the next one runs again
        await ctrl.log.wait_for("program_started", t0, WAIT, name="q")
        ctrl.faults.corrupt_next("primary")
        async with asyncio.timeout(WAIT):
            while True:
                size = struct.unpack(">i", await r.readexactly(4))[0]
                if size < 5:
                    break
                await r.readexactly(size - 4)
        w.close()


async def test_protective_stop_reported_on_primary():
    async with running() as ctrl:
        r, w = await asyncio.open_connection("127.0.0.1", ctrl.ports["primary"])
        await read_primary(r)
        ctrl.faults.protective_stop()
        _, payload = await robot_messages(r, 6)
        code, _, level = struct.unpack(">iii", payload[:12])
        assert code == 153 and level == 2
        _, payload = await robot_messages(r, 5)
        assert payload[8] == 3  # SAFETY_MODE message: PROTECTIVE_STOP
        w.close()


async def test_dashboard_faults_stall_corrupt_drop():
    async with running() as ctrl:
        _, cmd, w = await _dash(ctrl.ports["dashboard"])
        t0 = time.monotonic()
        ctrl.faults.stall("dashboard", 0.2)
        assert await cmd("robotmode") == "Robotmode: RUNNING"
        assert time.monotonic() - t0 >= 0.2  # answered, but late
        ctrl.faults.corrupt_next("dashboard")
        w.write(b"robotmode\n")
        assert await asyncio.wait_for(cmd.reader.readline(), WAIT) == b"\xff\xfe\x00\n"
        assert await cmd("robotmode") == "Robotmode: RUNNING"  # the next reply is fine again
        ctrl.faults.drop("dashboard")
        assert await asyncio.wait_for(cmd.reader.read(), WAIT) == b""
        w.close()


async def test_dashboard_pause_then_play_resumes_the_move():
    async with running() as ctrl:
        goal = ctrl.q + np.array([0.2, 0, 0, 0, 0, 0])
        qs = ", ".join(f"{x:.6f}" for x in goal)
        t0 = time.monotonic()
        await send_script(ctrl.ports["primary"], f"def mv():\n  movej([{qs}], a=2, v=0.4)\nend\n")
        await ctrl.log.wait_for("motion_start", t0, WAIT)
        _, cmd, w = await _dash(ctrl.ports["dashboard"])
        assert await cmd("pause") == "Pausing program"
        dec = await ctrl.log.wait_for("decel_start", t0, WAIT, cause="paused")
        await ctrl.log.wait_for("at_rest", dec.t, WAIT)
        assert abs(ctrl.q[0] - goal[0]) > 1e-3
        t1 = time.monotonic()
        assert await cmd("play") == "Starting program"
        await ctrl.log.wait_for("motion_end", t1, WAIT, kind="movej")
        assert ctrl.q == pytest.approx(goal, abs=1e-6)
        await ctrl.log.wait_for("program_stopped", t0, WAIT)
        w.close()
