"""A recorded run end to end on the doubles: record, report, summary, and a refused scenario
that leaves no record behind it moving anything."""

from __future__ import annotations

import pytest
from doubles import ListSink, default_cell, devices_for, plan_for
from test_executive_machine import FAST

from sdi_hw.config import load_scenario
from sdi_hw.executive.errors import ScenarioRefused
from sdi_hw.executive.session import run_paths, run_recorded
from sdi_hw.record import read_record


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
