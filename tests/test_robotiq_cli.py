"""``sdi fake gripper|ft300 --json`` and ``sdi probe gripper|ft``, as separate processes."""

from __future__ import annotations

import asyncio
import json
import signal
import sys

import pytest

from sdi_hw.fakes.robotiq.ft300_fake import FakeFT300
from sdi_hw.fakes.robotiq.gripper_fake import FakeGripper

WAIT_S = 20.0
SDI = [sys.executable, "-m", "sdi_hw.cli.main"]


async def run_sdi(*args: str) -> tuple[int, str, str]:
    proc = await asyncio.create_subprocess_exec(
        *SDI, *args, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE
    )
    async with asyncio.timeout(WAIT_S):
        out, err = await proc.communicate()
    return proc.returncode or 0, out.decode(), err.decode()


@pytest.mark.parametrize("device", ["gripper", "ft300"])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
async def test_fake_prints_its_port_and_stops_cleanly(device, sig):
    proc = await asyncio.create_subprocess_exec(
        *SDI,
        "fake",
        device,
        "--json",
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.PIPE,
    )
    try:
        async with asyncio.timeout(WAIT_S):
            line = await proc.stdout.readline()
        info = json.loads(line)
        assert info["port"].startswith("/dev/pts/")
        proc.send_signal(sig)
        async with asyncio.timeout(WAIT_S):
            rest, err = await proc.communicate()
        assert proc.returncode == 0, err.decode()
        assert rest == b""  # one JSON line only
        assert b"stopped" in err
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()


async def test_probe_gripper_prints_one_json_object():
    async with FakeGripper(activation_s=0.3) as fake:
        rc, out, _err = await run_sdi("probe", "gripper", fake.port, "--activate", "--json")
    assert rc == 0
    info = json.loads(out)
    assert info["activated"] is True and info["activation_state"] == "complete"
    assert info["position_count"] == fake.spec.open_count and info["width_mm"] == 85.0
    assert info["fault_code"] == 0 and info["fault"] is None
    assert info["object_status"] == "idle"


async def test_probe_gripper_reports_a_fault():
    async with FakeGripper(activation_s=0.3) as fake:
        fake.inject_fault(0x0E)
        rc, out, _ = await run_sdi("probe", "gripper", fake.port)
    info = json.loads(out)
    assert rc == 0 and info["fault_code"] == 0x0E and "overcurrent" in info["fault"]


async def test_probe_gripper_on_a_missing_port():
    rc, out, _ = await run_sdi("probe", "gripper", "/dev/does-not-exist-robotiq")
    assert rc == 1 and json.loads(out)["error"] == "RobotiqLinkError"


async def test_probe_ft_prints_one_json_object():
    async with FakeFT300(boot_stream=True) as fake:
        fake.corrupt_frames = 0
        rc, out, _err = await run_sdi("probe", "ft", fake.port, "--seconds", "0.5", "--json")
    assert rc == 0
    info = json.loads(out)
    assert info["serial"] == "FTS-1234" and info["firmware"] == "FTS-1.0.4"
    assert info["samples"] > 10 and 20 < info["rate_hz"] < 150
    assert len(info["mean_wrench"]) == 6 and info["crc_errors"] == 0
