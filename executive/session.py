"""One recorded insertion: plan, check, record, run, report — the only way a run is recorded.

``prepare`` plans the scenario (in a thread: the planner is CPU work) and checks it once,
before any device is touched; ``run_checked`` then opens the MCAP record, runs the executive
(under the operator's keys, or straight through with one stderr line per state), closes the
record and draws the PNG report over the scenario's grasp map (in a thread, so the loop stays
free). ``run_recorded`` is both at once, for devices that are connected already. ``sdi run``
(``sdi_hw.cli.insertion``) prepares, connects the cell, then runs.
"""

from __future__ import annotations

import asyncio
import dataclasses
import os
import time
from collections.abc import Callable, Coroutine, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from prompt_toolkit.input import Input

from sdi_hw.config.task import Scenario
from sdi_hw.executive.checks import CheckedRun, checked_run
from sdi_hw.executive.console import operate, straight_through
from sdi_hw.executive.health import RecordMonitor
from sdi_hw.executive.machine import Executive, RunSummary
from sdi_hw.executive.options import CellOptions
from sdi_hw.executive.ports import Devices, PlanLike
from sdi_hw.executive.report_job import scenario_grasp_map
from sdi_hw.executive.telemetry import RecordSink, TeeSink
from sdi_hw.record import RecordWriteFailed, RunRecorder
from sdi_hw.report import render_report

#: A coroutine run beside the executive (``on_executive``): e.g. a test aborting in a chosen
#: state and retrying; the run is over when both the first ``run()`` and the hook are.
ExecutiveHook = Callable[[Executive], Coroutine[Any, Any, None]]


@dataclass(frozen=True)
class RecordedRun:
    """What one recorded run produced: the summary, the record and (when drawn) the report."""

    summary: RunSummary
    record: Path
    report: Path | None

    def to_json(self) -> dict[str, Any]:
        """The summary's fields plus ``record`` and ``report`` (``sdi run --json``)."""
        out = dict(asdict(self.summary))
        out["record"] = str(self.record)
        out["report"] = None if self.report is None else str(self.report)
        return out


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


async def prepare(
    scenario: Scenario, *, plan: PlanLike | None = None, options: CellOptions | None = None
) -> CheckedRun:
    """Plan (unless ``plan`` is given) and check, in a thread; ``ScenarioRefused`` before any
    device is touched."""
    return await asyncio.to_thread(checked_run, scenario, plan, options)


async def run_checked(
    devices: Devices,
    run: CheckedRun,
    out_dir: str | Path,
    *,
    interactive: bool = True,
    inp: Input | None = None,
    grasp_map: Any | None = None,
    report: bool = True,
    also: RecordSink | None = None,
    on_executive: ExecutiveHook | None = None,
    paths: tuple[Path, Path] | None = None,
    quiet: bool = False,
    stop: asyncio.Event | None = None,
    metadata: Mapping[str, str] | None = None,
) -> RecordedRun:
    """Run a prepared insertion with its record and report; returns both paths and the summary.

    ``also`` gets every record message too (a live view, a test's listener). ``paths``: the
    record and report paths (``run_paths``) when the caller must know them before the run
    ends (the service shows them while it runs). ``quiet``: no stderr line per state without a
    terminal (the service logs its own). ``stop``: once set, the run is aborted if it still
    goes and ends as it stands, whatever the keys (``sdi run`` on a signal). ``metadata``: more
    of the record's metadata (the calibrations in force: ``record.calibrations``)."""
    sc = run.scenario
    record_path, png_path = paths or run_paths(Path(out_dir), sc)
    rec = RunRecorder(record_path, metadata={"scenario": sc.name, **(metadata or {})})
    # The record's writer is watched like a device: a run stops once it is no longer recorded.
    watched = dataclasses.replace(devices, health=(*devices.health, RecordMonitor(rec)))
    summary: RunSummary | None = None
    try:
        sink: RecordSink = rec if also is None else TeeSink(rec, also)
        ex = Executive.for_run(watched, run, sink=sink)
        try:
            summary = await _drive(ex, interactive, inp, on_executive, quiet, stop)
        finally:
            await ex.close()
    finally:
        try:
            await asyncio.to_thread(rec.close)
        except RecordWriteFailed:
            # Reported by the run's own fault (the summary names it), else raised here: the
            # record lost its end after the run was over.
            if not _faulted_on_record(summary):
                raise
    assert summary is not None  # _drive returned
    if rec.failure is not None:
        return RecordedRun(summary, record_path, None)  # no room for a report either
    if not report:
        return RecordedRun(summary, record_path, None)
    await draw_report(sc, record_path, png_path, grasp_map)
    return RecordedRun(summary, record_path, png_path)


def _faulted_on_record(summary: RunSummary | None) -> bool:
    return summary is not None and (summary.fault or {}).get("kind") == "RecordWriteFailed"


async def draw_report(
    sc: Scenario, record_path: Path, png_path: Path, grasp_map: Any | None = None
) -> Path:
    """The PNG report of a closed record over the scenario's grasp map (in threads: the loop
    stays free)."""
    gm = grasp_map if grasp_map is not None else await asyncio.to_thread(scenario_grasp_map, sc)
    await asyncio.to_thread(
        render_report, record_path, png_path, grasp_map=gm, title=f"{sc.name}: {sc.title}"
    )
    return png_path


async def _drive(
    ex: Executive,
    interactive: bool,
    inp: Input | None,
    on_executive: ExecutiveHook | None,
    quiet: bool = False,
    stop: asyncio.Event | None = None,
) -> RunSummary:
    """Run ``ex`` under the operator's keys or straight through, with the hook beside it (it
    may go on, retrying: the run is over when the hook is)."""
    hook = None if on_executive is None else asyncio.create_task(on_executive(ex))
    try:
        if interactive:
            summary = await operate(ex, inp=inp, stop=stop)
        else:
            summary = await (ex.run() if quiet else straight_through(ex))
        if hook is not None:
            await hook
            summary = ex.summary()
        return summary
    finally:
        if hook is not None and not hook.done():
            hook.cancel()
            await asyncio.gather(hook, return_exceptions=True)


async def run_recorded(
    devices: Devices,
    scenario: Scenario,
    out_dir: str | Path,
    *,
    plan: PlanLike | None = None,
    options: CellOptions | None = None,
    **kw: Any,
) -> RecordedRun:
    """``prepare`` then ``run_checked`` (keywords as there), on devices connected already."""
    run = await prepare(scenario, plan=plan, options=options)
    return await run_checked(devices, run, out_dir, **kw)
