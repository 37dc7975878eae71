"""Third-party clients against the fake: ur_rtde's RTDEReceiveInterface, and `sdi fake ur`."""

from __future__ import annotations

import asyncio
import json
import signal
import socket
import struct
import sys
from pathlib import Path

import pytest
from test_fake_ur_helpers import RawRTDE, run_child, running

# ur_rtde's constructor blocks forever if the controller never answers (spec §9.1) and holds
# the GIL while it waits, so it runs in a child process (``run_child``).
#: The fake as a process imports numpy, scipy and lark before it prints its ports.
CLI_START_TIMEOUT_S = 30.0

ROOT = Path(__file__).resolve().parents[1]

CHILD = """
import json, rtde_receive
r = rtde_receive.RTDEReceiveInterface("127.0.0.1")
out = {"connected": r.isConnected(), "pose": r.getActualTCPPose(), "q": r.getActualQ(),
       "timestamp": r.getTimestamp(), "robot_mode": r.getRobotMode(),
       "safety_mode": r.getSafetyMode(), "runtime_state": r.getRuntimeState()}
r.disconnect()
print(json.dumps(out), flush=True)
"""


def _port_free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


async def test_ur_rtde_receive_interface_reads_tcp_pose():
    # RTDEReceiveInterface takes no port argument: it always dials 30004.
    if not _port_free(30004):
        pytest.skip("127.0.0.1:30004 is taken; ur_rtde cannot be pointed at another port")
    async with running(ports={"rtde": 30004}) as ctrl:
        got = await run_child(CHILD)
        assert got["connected"] is True
        assert got["pose"] == pytest.approx(list(ctrl.tcp_pose), abs=1e-9)
        assert got["q"] == pytest.approx(list(ctrl.q), abs=1e-9)
        assert got["robot_mode"] == 7 and got["safety_mode"] == 1
        assert got["timestamp"] > 0
        # ur_rtde asked for its whole default recipe at 500 Hz and started streaming
        assert ctrl.log.find("rtde_connect")


@pytest.mark.slow
async def test_cli_prints_ports_serves_and_stops_on_sigterm():
    proc = await asyncio.create_subprocess_exec(
        sys.executable,
        "-m",
        "sdi_hw.cli.main",
        "fake",
        "ur",
        "--ephemeral",
        "--json",
        "--version",
        "3.x",
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.PIPE,
        cwd=ROOT,
    )
    try:
        async with asyncio.timeout(CLI_START_TIMEOUT_S):
            line = await proc.stdout.readline()
        ports = json.loads(line)
        assert set(ports) == {"rtde", "primary", "secondary", "realtime", "dashboard"}
        c = await RawRTDE.connect(ports["rtde"])
        assert struct.unpack(">IIII", await c.request("v"))[0] == 3
        await c.close()
        proc.send_signal(signal.SIGTERM)
        async with asyncio.timeout(CLI_START_TIMEOUT_S):
            rc = await proc.wait()
        assert rc == 0
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()
