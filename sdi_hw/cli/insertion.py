"""One insertion end to end, on the simulated cell or on a cell file's devices: what ``sdi run``
and ``sdi trials`` run, and what tests and benches call (not a command).

``insert_once`` loads the options (``sdi_hw.executive.options.run_options``, with the cell
file's ``[executive]`` table), plans and checks the run before anything starts
(``session.prepare``), starts the simulated cell as a child process unless a cell file is given
(``sdi_hw.fakes.cell_process.SimChild``), connects the drivers (``sdi_hw.executive.cell``), runs
and records (``session.run_checked``) and stops everything again, whatever happens. It sits on
top of the layers: the executive may not import the fakes. With a cell file it holds the cell
(``sdi_hw.service.lock``), so that it and a running ``sdi service`` never drive one arm.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from prompt_toolkit.input import Input

from sdi_hw.cli.run_signals import RunSignals
from sdi_hw.config.cell import load_cell_config
from sdi_hw.config.commissioning import flange_views
from sdi_hw.config.task import Scenario
from sdi_hw.executive.cell import connect_cell
from sdi_hw.executive.errors import ScenarioRefused
from sdi_hw.executive.health import SHARED_HOST
from sdi_hw.executive.options import CellOptions, run_options
from sdi_hw.executive.ports import PlanLike
from sdi_hw.executive.session import ExecutiveHook, RecordedRun, prepare, run_checked
from sdi_hw.executive.start_pose import check_at_home
from sdi_hw.fakes.cell_process import SimChild
from sdi_hw.output import progress
from sdi_hw.record.calibrations import calibration_metadata
from sdi_hw.service.lock import hold_cell


@dataclass(frozen=True)
class RunOutcome(RecordedRun):
    """What one insertion produced; ``sim``: the simulated cell's ground truth
    (``SimCell.final_report``), None on real devices."""

    sim: dict[str, Any] | None = None

    def to_json(self) -> dict[str, Any]:
        """``RecordedRun.to_json`` plus, on the simulated cell, ``inserted`` and ``dropped``."""
        out = super().to_json()
        if self.sim is not None:
            out["inserted"] = bool(self.sim["world"]["part_inserted"])
            out["dropped"] = bool(self.sim["world"]["part_dropped"])
        return out


async def insert_once(
    sc: Scenario,
    *,
    out_dir: str | Path = "runs",
    config: str | Path | None = None,
    faults: str | None = None,
    interactive: bool = False,
    options: CellOptions | None = None,
    plan: PlanLike | None = None,
    on_executive: ExecutiveHook | None = None,
    on_sim: Callable[[SimChild], None] | None = None,
    sim_args: Sequence[str] | None = None,
    report: bool = True,
    inp: Input | None = None,
    signals: RunSignals | None = None,
) -> RunOutcome:
    """One insertion of ``sc``: on the simulated cell (a child process), or on ``config``'s
    devices, whose cell is held meanwhile (``hold_cell``: refused while a service or another
    ``sdi run`` holds it). The scenario and plan are checked before any device is touched;
    ``options`` replaces ``run_options`` (with the cell file's ``[executive]`` table) when
    given. ``signals``: SIGINT / SIGTERM abort the run and end it (``RunSignals``)."""
    cfg = None if config is None else load_cell_config(config)
    if config is not None and getattr(plan, "overridden", None):
        # A plan past the planner's window (``planner.plan(beyond_window=True)``) is for the
        # simulated cell only: no real part is risked on what the planner refuses.
        raise ScenarioRefused(
            f"scenario {sc.name}: a plan past the planner's window runs on the simulated cell "
            f"only: {'; '.join(plan.overridden)}"  # type: ignore[union-attr]
        )
    if options is None:
        options = run_options(None if cfg is None else cfg.executive)
    async with contextlib.AsyncExitStack() as stack:
        if config is not None:
            stack.enter_context(hold_cell(config))
        if signals is not None:
            signals.install()
            stack.callback(signals.remove)
            on_executive = signals.hook(on_executive)
        run = await prepare(sc, plan=plan, options=options)
        sim: SimChild | None = None
        if cfg is None:
            sim = SimChild(sc.name, faults=faults, extra_args=list(sim_args or []))
            stack.push_async_callback(sim.stop)
            progress(f"starting the simulated cell ({sc.name}) ...")
            await sim.start()
            progress(f"simulated cell running (pid {sim.pid}; its log: {sim.log_path})")
            if on_sim is not None:
                on_sim(sim)
            cfg = load_cell_config(sim.config_path)
        progress("connecting the drivers ...")
        # The simulated cell shares this host's cores: its streams pause for scheduling.
        limits = SHARED_HOST if sim is not None else None
        # The view poses: the cell file's [poses] (taught, or the simulated cell's own).
        cell = await connect_cell(cfg, flange_views(cfg.poses), stack, limits=limits)
        check_at_home(cell.arm.tcp_pose(), cfg.ur.tcp, cfg.poses)  # before anything moves
        if signals is not None:
            signals.arm = cell.arm
        done = await run_checked(
            cell.devices,
            run,
            out_dir,
            interactive=interactive,
            on_executive=on_executive,
            report=report,
            inp=inp,
            also=cell.relay,
            stop=None if signals is None else signals.stop,
            metadata=calibration_metadata(cfg.calibration),
        )
    return RunOutcome(done.summary, done.record, done.report, None if sim is None else sim.final)
