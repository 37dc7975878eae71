"""One recorded insertion: the executive with a run record and a PNG report beside it.

This is what ``sdi run`` does around the executive once it has connected devices: open the
MCAP record, run (under the operator's keys, or straight through), close the record, draw the
report over the scenario's grasp map. The report is drawn in a thread so the loop stays free.
"""

from __future__ import annotations

import asyncio
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from prompt_toolkit.input import Input

from sdi_hw.config.task import Scenario
from sdi_hw.executive.console import operate
from sdi_hw.executive.machine import Executive, RunSummary
from sdi_hw.executive.ports import Devices, PlanLike
from sdi_hw.executive.procedure import CellOptions
from sdi_hw.executive.telemetry import RecordSink, TeeSink
from sdi_hw.record import RunRecorder
from sdi_hw.report import gamma_levels, render_report


@dataclass(frozen=True)
class RecordedRun:
    summary: RunSummary
    record: Path
    report: Path | None


def scenario_grasp_map(sc: Scenario) -> Any:
    """The scenario's (γ, θ, ψ) force-closure grid from ``sdi_hw.mechanics``, as report levels."""
    from sdi_hw.mechanics.contacts import ContactModel
    from sdi_hw.mechanics.grasp_map import grasp_map

    f = sc.friction
    model = ContactModel(f.mu_a, f.mu_b, f.mu_g, sc.part.thickness_mm / sc.part.length_mm)
    return gamma_levels(grasp_map(model=model))


def run_paths(out_dir: Path, sc: Scenario) -> tuple[Path, Path]:
    """A new run's record and report paths, named by the time and scenario; the record file is
    created here, exclusively, so that two runs started in the same second (``sdi trials
    --jobs``) never write one file (they did: two battery trials, one torn record)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = time.strftime("%Y%m%d-%H%M%S") + f"-{sc.name}"
    name, k = stem, 1
    while True:
        try:
            os.close(os.open(out_dir / f"{name}.mcap", os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            k += 1
            name = f"{stem}-{k}"
            continue
        return out_dir / f"{name}.mcap", out_dir / f"{name}.png"


async def run_recorded(
    devices: Devices,
    scenario: Scenario,
    out_dir: str | Path,
    *,
    plan: PlanLike | None = None,
    options: CellOptions | None = None,
    interactive: bool = True,
    inp: Input | None = None,
    grasp_map: Any | None = None,
    report: bool = True,
    also: RecordSink | None = None,
) -> RecordedRun:
    """Run one insertion with its record and report; returns both paths and the summary.

    ``also`` gets every record message too (a live view, a test's listener)."""
    record_path, png_path = run_paths(Path(out_dir), scenario)
    rec = RunRecorder(record_path, metadata={"scenario": scenario.name})
    try:
        sink: RecordSink = rec if also is None else TeeSink(rec, also)
        ex = Executive(devices, scenario, plan, options=options, sink=sink)
        try:
            summary = await operate(ex, inp=inp) if interactive else await ex.run()
        finally:
            await ex.close()
    finally:
        await asyncio.to_thread(rec.close)
    if not report:
        return RecordedRun(summary, record_path, None)
    gm = (
        grasp_map
        if grasp_map is not None
        else await asyncio.to_thread(scenario_grasp_map, scenario)
    )
    await asyncio.to_thread(
        render_report,
        record_path,
        png_path,
        grasp_map=gm,
        title=f"{scenario.name}: {scenario.title}",
    )
    return RecordedRun(summary, record_path, png_path)
