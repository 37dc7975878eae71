"""The MCAP run recorder and its reader: round trip, schemas, a writer killed mid-run, torn
files, and the executive's record of a full run."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from sdi_hw.record import RecordWriteFailed, RunRecorder, read_record
from sdi_hw.record.schemas import CHANNELS

ROOT = Path(__file__).resolve().parents[1]

KILLED_WRITER = r"""
import os, sys, time
from sdi_hw.record import RunRecorder
r = RunRecorder(sys.argv[1])
r.write("/executive/state", {"from": "idle", "to": "locate_part", "trigger": "start"})
for n in range(int(sys.argv[2])):
    r.write("/ft300/wrench", {"t_s": n * 0.01, "fx": float(n), "fy": 0.0, "fz": 1.0})
# Wait until the writer thread has taken everything off the queue and closed a chunk.
deadline = time.monotonic() + 10
while r.count < int(sys.argv[2]) + 1 and time.monotonic() < deadline:
    time.sleep(0.01)
time.sleep(float(sys.argv[3]))
print(r.count, flush=True)
os._exit(0)
"""


def test_round_trip_with_schemas(tmp_path):
    path = tmp_path / "run.mcap"
    with RunRecorder(path, metadata={"scenario": "card"}) as rec:
        rec.write("/executive/state", {"from": "idle", "to": "locate_part", "trigger": "start"})
        for i in range(500):
            rec.write("/ft300/wrench", {"t_s": i / 100, "fx": np.float64(i), "fy": 0.0, "fz": 1.0})
        rec.write("/custom/thing", {"a": [1, 2, 3]})
    r = read_record(path)
    assert r.complete and r.count == 502
    assert [p["fx"] for p in r.topic("/ft300/wrench")][:3] == [0.0, 1.0, 2.0]
    assert r.topic("/executive/state")[0]["to"] == "locate_part"
    # The indexed reader (what Foxglove uses) sees the channels with their JSON schemas.
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: c for c in summary.channels.values()}
        assert topics["/ft300/wrench"].message_encoding == "json"
        schema = summary.schemas[topics["/ft300/wrench"].schema_id]
        assert schema.encoding == "jsonschema"
        assert json.loads(schema.data) == CHANNELS["/ft300/wrench"][1]
        times = [m.log_time for _, _, m in reader.iter_messages(topics=["/ft300/wrench"])]
    assert times == sorted(times) and times[0] > 1.6e18  # ns since the epoch


def test_write_does_not_block_and_is_dropped_after_close(tmp_path):
    rec = RunRecorder(tmp_path / "r.mcap")
    t0 = time.perf_counter()
    for i in range(5000):
        rec.write("/ur/tcp_pose", {"t_s": i, "pose": [0.1] * 6})
    per_write = (time.perf_counter() - t0) / 5000
    rec.close()
    rec.write("/log", {"message": "late"})
    rec.close()
    r = read_record(tmp_path / "r.mcap")
    assert r.count == 5000 and "/log" not in r.messages
    assert per_write < 1e-3  # generous: a queue put, far from a file write


def test_writer_errors_surface_on_close(tmp_path):
    rec = RunRecorder(tmp_path / "bad.mcap")
    rec.write("/log", {"message": object()})
    with pytest.raises(RecordWriteFailed, match="cannot be written"):
        rec.close()


@pytest.mark.parametrize("wait_s", [0.0, 0.8])
def test_a_killed_writer_leaves_a_readable_record(tmp_path, wait_s):
    """os._exit before close: the reader recovers the completed chunks. After waiting past
    the flush period, every message written is recovered."""
    path = tmp_path / "killed.mcap"
    out = subprocess.run(
        [sys.executable, "-c", KILLED_WRITER, str(path), "3000", str(wait_s)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
        check=True,
    )
    written = int(out.stdout.strip())
    r = read_record(path)
    assert not r.complete
    assert r.count <= written
    if wait_s > 0:
        assert r.count == written
    fx = [p["fx"] for p in r.topic("/ft300/wrench")]
    assert fx == [float(i) for i in range(len(fx))]  # a prefix, in order, nothing garbled


def test_torn_files_at_any_length_read_a_prefix(tmp_path):
    path = tmp_path / "full.mcap"
    with RunRecorder(path) as rec:
        for i in range(3000):
            rec.write("/ft300/wrench", {"t_s": i, "fx": float(i), "fy": 0.0, "fz": 0.0})
    data = path.read_bytes()
    for cut in range(0, len(data), max(1, len(data) // 60)):
        part = tmp_path / "cut.mcap"
        part.write_bytes(data[:cut])
        r = read_record(part)
        fx = [p["fx"] for p in r.topic("/ft300/wrench")]
        assert fx == [float(i) for i in range(len(fx))]
    assert read_record(path).complete


async def test_executive_run_record(tmp_path):
    sys.path.insert(0, str(ROOT / "tests"))
    from doubles import ListSink, default_cell, devices_for, plan_for
    from test_executive_machine import FAST

    from sdi_hw.config import load_scenario
    from sdi_hw.executive.machine import Executive

    sc = load_scenario("card", FAST)
    cell = default_cell(sc)
    path = tmp_path / "card.mcap"
    rec = RunRecorder(path)
    states = ListSink(cell)

    class Tee:
        def write(self, topic, payload, log_time_ns=None):
            states.write(topic, payload, log_time_ns)
            rec.write(topic, payload, log_time_ns)

    ex = Executive(devices_for(cell), sc, plan_for(sc), sink=Tee())
    try:
        async with asyncio.timeout(20):
            summary = await ex.run()
    finally:
        await ex.close()
    await asyncio.to_thread(rec.close)
    assert summary.success
    r = read_record(path)
    assert r.complete
    for topic in (
        "/executive/state",
        "/ft300/wrench",
        "/ur/tcp_pose",
        "/gripper/status",
        "/commands",
        "/log",
        "/executive/segment",
    ):
        assert r.topic(topic), topic
    assert [m["to"] for m in r.topic("/executive/state")][-1] == "done"
    assert len(r.topic("/commands")) == len(cell.calls)


async def test_pose_tap_survives_a_stale_state_stream():
    from sdi_hw.executive.telemetry import tap_pose

    class FlakyArm:
        def __init__(self):
            self.n = 0
            self.enough = asyncio.Event()

        def tcp_pose(self):
            self.n += 1
            if self.n > 12:
                self.enough.set()
            if 3 <= self.n <= 6:
                raise RuntimeError("no fresh RTDE state")
            return [0.1] * 6

    class Sink:
        def __init__(self):
            self.rows = []

        def write(self, topic, payload, log_time_ns=None):
            self.rows.append((topic, payload))

    arm, sink = FlakyArm(), Sink()
    task = asyncio.create_task(tap_pose(arm, sink, period_s=0.001))
    try:
        async with asyncio.timeout(10):
            await arm.enough.wait()
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
    logs = [p for t, p in sink.rows if t == "/log"]
    poses = [p for t, p in sink.rows if t == "/ur/tcp_pose"]
    assert len(logs) == 1 and "no fresh RTDE state" in logs[0]["message"]
    assert len(poses) >= 8
