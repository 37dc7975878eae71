"""The service's report drawn in a child process (``executive.report_job``): the PNG of a real
run record over the scenario's grasp map; a record that cannot be read is ``ReportFailed``
with the child's reason; a drawer that outlives its time is ``ReportTimeout`` and is killed;
a cancelled caller leaves no child behind."""

from __future__ import annotations

import asyncio
import os
from pathlib import Path

import pytest
from test_record_report import PNG, record_run

from sdi_hw.config import load_scenario
from sdi_hw.executive import report_job
from sdi_hw.executive.errors import ReportFailed, ReportTimeout
from sdi_hw.executive.report_job import draw_report_apart


def pids_running(module: str) -> list[int]:
    """This process's children running ``module``."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            cmd = Path(f"/proc/{entry}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[1]) == os.getpid() and fields[0] != "Z" and module.encode() in cmd:
            out.append(int(entry))
    return out


@pytest.mark.timeout(180)
async def test_the_report_of_a_record_is_drawn_by_a_child(tmp_path: Path) -> None:
    record = tmp_path / "run.mcap"
    await record_run(record)
    png = tmp_path / "out" / "run.png"
    assert await draw_report_apart(load_scenario("card"), record, png) == png
    assert png.read_bytes()[:8] == PNG
    assert not pids_running(report_job.__name__)


@pytest.mark.timeout(120)
async def test_a_record_that_cannot_be_read_is_a_report_failure(tmp_path: Path) -> None:
    record = tmp_path / "missing.mcap"
    with pytest.raises(
        ReportFailed, match=r"the report drawer exited 1: FileNotFoundError: .*missing\.mcap.$"
    ):
        await draw_report_apart(load_scenario("card"), record, tmp_path / "r.png")
    assert not (tmp_path / "r.png").exists()


@pytest.mark.timeout(120)
async def test_a_drawer_past_its_time_is_killed(tmp_path: Path) -> None:
    record = tmp_path / "run.mcap"
    await record_run(record)
    with pytest.raises(ReportTimeout, match=r"longer than 0\.05 s"):
        await draw_report_apart(load_scenario("card"), record, tmp_path / "r.png", timeout_s=0.05)
    assert not pids_running(report_job.__name__)


@pytest.mark.timeout(120)
async def test_a_cancelled_caller_leaves_no_drawer(tmp_path: Path) -> None:
    record = tmp_path / "run.mcap"
    await record_run(record)
    task = asyncio.create_task(draw_report_apart(load_scenario("card"), record, tmp_path / "r.png"))
    async with asyncio.timeout(60):
        while not pids_running(report_job.__name__):  # noqa: ASYNC110 - another process
            await asyncio.sleep(0.01)
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    assert not pids_running(report_job.__name__)
    assert not (tmp_path / "r.png").exists()
