"""The PNG report: rendered from a real run record (doubles), with and without a grasp map,
and from a record recovered after a crash."""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path

import numpy as np
import pytest

from sdi_hw.record import RunRecorder, read_record
from sdi_hw.report import GraspMap, phase_spans, render_report

ROOT = Path(__file__).resolve().parents[1]
PNG = b"\x89PNG\r\n\x1a\n"


async def record_run(path: Path, name: str = "card") -> None:
    sys.path.insert(0, str(ROOT / "tests"))
    from doubles import ListSink, default_cell, devices_for, plan_for
    from test_executive_machine import FAST

    from sdi_hw.config import load_scenario
    from sdi_hw.executive.machine import Executive

    sc = load_scenario(name, FAST)
    cell = default_cell(sc)
    rec = RunRecorder(path)
    states = ListSink(cell)

    class Tee:
        def write(self, topic, payload, log_time_ns=None):
            states.write(topic, payload, log_time_ns)
            rec.write(topic, payload, log_time_ns)

    ex = Executive(devices_for(cell), sc, plan_for(sc), sink=Tee())
    try:
        async with asyncio.timeout(20):
            assert (await ex.run()).success
    finally:
        await ex.close()
        await asyncio.to_thread(rec.close)


def toy_map() -> GraspMap:
    th = np.arange(0, 91, 1.0)
    ps = np.arange(0, 91, 1.0)
    tt, pp = np.meshgrid(th, ps)
    return GraspMap(th, ps, (tt + pp < 120).astype(float))


async def test_report_from_a_run(tmp_path):
    path = tmp_path / "run.mcap"
    await record_run(path)
    rec = read_record(path)
    spans = phase_spans(rec)
    assert [s for s, _, _ in spans][:3] == ["locate_part", "grasp", "locate_hole"]
    assert all(b >= a for _, a, b in spans)
    out = render_report(rec, tmp_path / "run.png", grasp_map=toy_map())
    data = out.read_bytes()
    assert data.startswith(PNG) and len(data) > 20_000
    # Without a map, and straight from the file path.
    out2 = render_report(path, tmp_path / "nomap.png")
    assert out2.read_bytes().startswith(PNG)


async def test_report_refuses_a_map_of_the_wrong_shape(tmp_path):
    path = tmp_path / "run.mcap"
    await record_run(path)
    bad = GraspMap([0, 1, 2], [0, 1], np.zeros((3, 3)))
    with pytest.raises(ValueError, match="shape"):
        render_report(path, tmp_path / "x.png", grasp_map=bad)


def test_report_from_an_unfinished_record(tmp_path):
    path = tmp_path / "torn.mcap"
    with RunRecorder(path) as rec:
        rec.write("/executive/state", {"from": "idle", "to": "locate_part", "trigger": "start"})
        for i in range(400):
            rec.write("/ft300/wrench", {"t_s": i, "fx": 0.0, "fy": 0.0, "fz": float(i % 7)})
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    rec = read_record(path)
    assert not rec.complete
    out = render_report(rec, tmp_path / "torn.png")
    assert out.read_bytes().startswith(PNG)


async def test_report_with_the_mechanics_grasp_map(tmp_path):
    from sdi_hw.mechanics.contacts import ContactModel
    from sdi_hw.mechanics.grasp_map import grasp_map
    from sdi_hw.report import gamma_levels

    grid = grasp_map(thetas_deg=np.arange(0.5, 90, 3.0), model=ContactModel(0.5, 0.2, 0.0))
    levels = gamma_levels(grid)
    assert levels.closure.shape == (len(grid.psis_deg), len(grid.thetas_deg))
    assert set(np.unique(levels.closure)) <= {0.0, *map(float, grid.gammas)}
    path = tmp_path / "run.mcap"
    await record_run(path)
    out = render_report(path, tmp_path / "fig.png", grasp_map=levels)
    assert out.read_bytes().startswith(PNG)
