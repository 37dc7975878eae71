"""Driver and fake in separate processes: ``sdi probe ur`` end to end, and the watchdog when the
whole client process stalls (its event loop blocked: no heartbeat, no reading)."""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import signal
import sys
import time
from collections.abc import AsyncIterator
from pathlib import Path

import numpy as np
import pytest

from sdi_hw.config.ur import URConfig
from sdi_hw.drivers.ur import mailbox as mb
from sdi_hw.drivers.ur.arm import Arm
from sdi_hw.drivers.ur.errors import WatchdogTripped

ROOT = Path(__file__).resolve().parents[1]
SDI = [sys.executable, "-m", "sdi_hw.cli.main"]
#: Process start-up (imports numpy, scipy, lark) on a busy 2-core machine.
START_TIMEOUT_S = 30.0
WAIT = 10.0


@pytest.fixture
async def fake_process() -> AsyncIterator[dict[str, int]]:
    proc = await asyncio.create_subprocess_exec(
        *SDI, "fake", "ur", "--ephemeral", "--json", "--unlock-delay-s", "0.2",
        cwd=ROOT, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.DEVNULL,
    )  # fmt: skip
    assert proc.stdout is not None
    try:
        async with asyncio.timeout(START_TIMEOUT_S):
            line = await proc.stdout.readline()
        yield json.loads(line)
    finally:
        with contextlib.suppress(ProcessLookupError):
            proc.send_signal(signal.SIGTERM)
        async with asyncio.timeout(START_TIMEOUT_S):
            await proc.wait()


@pytest.mark.slow
async def test_sdi_probe_ur_against_the_fake_process(fake_process: dict[str, int]) -> None:
    p = fake_process
    proc = await asyncio.create_subprocess_exec(
        *SDI, "probe", "ur", "127.0.0.1", "--json",
        "--rtde-port", str(p["rtde"]), "--primary-port", str(p["primary"]),
        "--secondary-port", str(p["secondary"]), "--dashboard-port", str(p["dashboard"]),
        cwd=ROOT, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )  # fmt: skip
    async with asyncio.timeout(START_TIMEOUT_S):
        out, err = await proc.communicate()
    assert proc.returncode == 0, err.decode()
    lines = out.decode().strip().splitlines()
    assert len(lines) == 1
    obj = json.loads(lines[0])
    assert obj["controller_version"] == "5.11.1.108318"
    assert obj["robot_mode"] == "RUNNING"
    assert obj["safety_mode"] == "NORMAL"
    assert set(obj) >= {"runtime_state", "tcp_pose", "joints"}


@pytest.mark.slow
async def test_watchdog_when_the_client_process_stalls(fake_process: dict[str, int]) -> None:
    p = fake_process
    cfg = URConfig(
        rtde_port=p["rtde"],
        primary_port=p["primary"],
        secondary_port=p["secondary"],
        realtime_port=p["realtime"],
        dashboard_port=p["dashboard"],
    )
    async with Arm(cfg) as arm:
        y0 = arm.tcp_pose()[1]
        seq = await arm.speed_l([0, 0.05, 0, 0, 0, 0], time_s=5.0)
        await arm.rtde.wait_for(lambda s: abs(s["actual_TCP_speed"][1]) > 0.01, WAIT)
        # Block this whole process for 0.6 s: no heartbeat and no reading, as in a hang.
        stalled = time.monotonic()
        time.sleep(0.6)  # noqa: ASYNC251 - the stall is the point of the test
        assert time.monotonic() - stalled >= 0.6
        with pytest.raises(WatchdogTripped):
            await arm.wait_done(seq, WAIT)
        state = await arm.rtde.wait_for(lambda s: True, WAIT)
        assert int(state[mb.TRIPS]) >= 1
        assert float(np.linalg.norm(state["actual_TCP_speed"][:3])) < 1e-3
        # It moved less than it would have in 0.6 s at 0.05 m/s had the watchdog not fired.
        assert abs(arm.tcp_pose()[1] - y0) < 0.05 * 0.6
        assert state["runtime_state"] == 2
        await arm.idle()  # heartbeats flow again: the program accepts commands
