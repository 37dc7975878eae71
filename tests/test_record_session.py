"""A recorded run end to end on the doubles: record, report, summary, a refused scenario
that leaves no record behind it moving anything, and a disk that fills mid-run."""

from __future__ import annotations

import errno
import io
from pathlib import Path
from typing import Any

import pytest
from doubles import ListSink, default_cell, devices_for, plan_for
from test_executive_machine import FAST

from sdi_hw.config import load_scenario
from sdi_hw.executive.errors import ScenarioRefused
from sdi_hw.executive.session import run_paths, run_recorded
from sdi_hw.record import read_record, writer


async def test_recorded_run_writes_record_and_report(tmp_path):
    sc = load_scenario("drycell", FAST)
    cell = default_cell(sc)
    res = await run_recorded(
        devices_for(cell), sc, tmp_path, plan=plan_for(sc), interactive=False, also=ListSink(cell)
    )
    assert res.summary.success
    r = read_record(res.record)
    assert r.complete and r.topic("/executive/summary")[-1]["success"] is True
    assert res.report is not None and res.report.read_bytes()[:4] == b"\x89PNG"
    # Every command the devices saw is in the record.
    assert len(r.topic("/commands")) == len(cell.calls)


async def test_refused_scenario_moves_nothing(tmp_path):
    sc = load_scenario("card", {"variants": {"pre_tilt_deg": 80}})
    cell = default_cell(sc)
    with pytest.raises(ScenarioRefused):
        await run_recorded(devices_for(cell), sc, tmp_path, plan=plan_for(sc), interactive=False)
    assert cell.calls == []


def test_runs_started_in_one_second_get_their_own_files(tmp_path, monkeypatch):
    # Two trials of `sdi trials --jobs 2` start together: one file each, never one shared.
    monkeypatch.setattr("sdi_hw.executive.session.time.strftime", lambda fmt: "20261215-021016")
    sc = load_scenario("battery")
    first, second, third = (run_paths(tmp_path, sc) for _ in range(3))
    assert len({first[0], second[0], third[0]}) == 3
    assert len({first[1], second[1], third[1]}) == 3
    assert second[0].name == "20261215-021016-battery-2.mcap"
    assert all(p[0].exists() for p in (first, second, third))


class _Disk:
    """A disk that fills when the run enters ``state``: from then on every write is ENOSPC."""

    def __init__(self, state: str) -> None:
        self.state, self.full = state, False
        disk = self

        class File(io.FileIO):
            def write(self, b: Any) -> int:
                if disk.full:
                    raise OSError(errno.ENOSPC, "No space left on device")
                return super().write(b)

        self.File = File


async def test_a_disk_that_fills_mid_run_faults_it_with_the_arm_stopped(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A run goes on only while it is recorded: the record's writer fails at its next chunk
    # after the disk fills (in approach), and the health watcher faults the run where it is.
    monkeypatch.setattr(writer, "FLUSH_PERIOD_S", 0.02)
    sc = load_scenario("drycell", FAST)
    cell = default_cell(sc)
    disk = _Disk("approach")
    real_open = Path.open

    def disk_open(self: Path, mode: str = "r", *a: Any, **kw: Any) -> Any:
        if self.suffix == ".mcap" and "w" in mode:
            return disk.File(str(self), "w")
        return real_open(self, mode, *a, **kw)

    class Sink(ListSink):
        def write(self, topic: str, payload: dict[str, Any], log_time_ns: int | None = None):
            super().write(topic, payload, log_time_ns)
            if topic == "/executive/state" and payload["to"] == disk.state:
                disk.full = True

    monkeypatch.setattr(Path, "open", disk_open)
    res = await run_recorded(
        devices_for(cell), sc, tmp_path, plan=plan_for(sc), interactive=False, also=Sink(cell)
    )
    monkeypatch.undo()
    s = res.summary
    assert s.state == "fault" and s.fault is not None, s
    assert s.fault["kind"] == "RecordWriteFailed" and s.fault["readings"]["device"] == "record"
    assert "cannot be written" in s.fault["error"] and "No space left" in s.fault["error"]
    assert s.stopped_in in ("approach", "contact_g"), s  # within a chunk of the disk filling
    assert ("arm", "stop") in [(c[0], c[1]) for c in cell.calls], "the arm was stopped"
    assert res.report is None  # no room for it
    r = read_record(res.record)
    assert not r.complete  # what was written before the disk filled reads back
    # (the last chunk, from about the disk's filling on, is lost)
    assert [m["to"] for m in r.topic("/executive/state")][:2] == ["locate_part", "grasp"]
