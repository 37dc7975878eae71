"""``sdi run``: one insertion through the executive, on the simulated cell or on real devices.

Without ``--config`` it starts the simulated cell (``sdi sim --json``) in a child process,
connects the real drivers to it over the wire (RTDE/TCP, the grippers' ptys, HTTP MJPEG), runs
one insertion and stops the child again, whatever happens (error, Ctrl-C). With ``--config
cell.toml`` the same code runs on the devices that file names. Every run writes an MCAP run
record and a PNG report into ``--out`` and prints their paths.

The pieces are usable from Python (``tests/test_run_*.py``, ``sdi trials``, ``bench/``):
``SimChild`` (the child cell), ``connect_cell`` (drivers → ``Devices``), ``insert_once`` (one
recorded run, with an ``on_executive`` hook a test uses to abort in a given state).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import ctypes
import json
import signal
import sys
import tempfile
import time
from collections.abc import Awaitable, Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from prompt_toolkit.input import Input

from sdi_hw.cli.scenario_args import add_scenario_arguments, scenario_from_args
from sdi_hw.config.cell import CellConfig, load_cell_config
from sdi_hw.config.task import Scenario
from sdi_hw.drivers.camera.camera import Camera
from sdi_hw.drivers.camera.locate import TagLocator
from sdi_hw.drivers.camera.pose_history import PoseHistory
from sdi_hw.drivers.robotiq.ft300 import FT300
from sdi_hw.drivers.robotiq.gripper import Gripper
from sdi_hw.drivers.ur.arm import Arm
from sdi_hw.errors import SdiError
from sdi_hw.executive.adapters import devices_from_drivers
from sdi_hw.executive.checks import check_run
from sdi_hw.executive.console import operate, progress_line
from sdi_hw.executive.errors import ScenarioRefused
from sdi_hw.executive.machine import Executive, RunSummary
from sdi_hw.executive.ports import Devices, PlanLike
from sdi_hw.executive.procedure import CellOptions
from sdi_hw.executive.session import run_paths, scenario_grasp_map
from sdi_hw.geometry import invert, matrix_to_pose, pose_to_matrix
from sdi_hw.output import emit_json, progress
from sdi_hw.planner import plan as plan_scenario
from sdi_hw.record import RunRecorder
from sdi_hw.report import render_report

HELP = "run one insertion (on the simulated cell unless --config names real devices)"

#: The child cell's first line (its endpoints) may take this long: it imports MuJoCo, builds
#: the world and opens five servers and two ptys on a shared 2-core machine (~3 s idle).
SIM_START_TIMEOUT_S = 60.0
#: SIGTERM → exit of the child cell (it stops every fake and the world's thread, ~0.5 s);
#: after this it is killed.
SIM_STOP_TIMEOUT_S = 10.0
#: The hand's camera sees a tag only from its view pose, and the arm moves back from there
#: (a 2–3 s move at the view speed) before the executive checks the sighting's age, so the run
#: accepts sightings this old (the executive's default, 1 s, is for a camera that stays put).
VISION_MAX_AGE_S = 6.0
#: One sighting: the move to the view pose, the frames averaged, the move back.
VISION_TIMEOUT_S = 20.0
#: Speed and acceleration of the moves to and from a view pose (the arm's configured maximum
#: speed is 0.25 m/s; nothing is held or touched on these moves but the part in the hand).
VIEW_SPEED_M_S = 0.25
VIEW_ACCEL_M_S2 = 0.8
#: Settling time after arriving at a view pose before frames count: the soft weld of the
#: simulated tool (and a real arm's vibration) settles within ~0.2 s.
VIEW_SETTLE_S = 0.3
#: Dwell after the grasp reports the object (s) and the back-off budget after a contact
#: guard (mm): ``CellOptions.grasp_settle_s`` / ``relieve_max_mm`` (off by default there).
GRASP_SETTLE_S = 0.3
RELIEVE_MAX_MM = 2.0
#: Back-off speed (mm/s, ``CellOptions.relieve_mm_s``): 2 rather than 1 halves the back-off
#: after every contact guard (~0.5 s each on the expedited card: a 31–35 N press on a
#: ~60 N/mm contact); the guard's reaction then leaves the reading ~3 N further below the
#: threshold than at 1 mm/s (the contact eased by ~0.05 mm, not lost in any run seen).
RELIEVE_MM_S = 2.0
#: Linux prctl option: deliver a signal to the child when its parent dies.
_PR_SET_PDEATHSIG = 1


class RunError(SdiError):
    """``sdi run`` could not start, connect or finish (names what and why)."""


# --- the child cell -------------------------------------------------------------------------


def _die_with_parent() -> None:  # pragma: no cover - runs in the child before exec
    """SIGTERM the child cell if this process dies without stopping it (no orphans)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


class SimChild:
    """``sdi sim --json --config-out`` in a child process: start, read where it is, stop.

    The child runs in its own session, so a Ctrl-C at the terminal reaches only ``sdi run``,
    which stops the arm first and the cell after; it also gets SIGTERM if ``sdi run`` dies.
    """

    def __init__(
        self,
        scenario: str,
        *,
        faults: str | None = None,
        workdir: str | Path | None = None,
        log_path: str | Path | None = None,
        extra_args: list[str] | None = None,
    ) -> None:
        self.scenario = scenario
        self.faults = faults
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        if workdir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="sdi-run-")
            workdir = self._tmp.name
        self.config_path = Path(workdir) / "cell.toml"
        self.log_path = Path(log_path) if log_path else Path(workdir) / "sim.log"
        self.extra_args = list(extra_args or [])
        self.proc: asyncio.subprocess.Process | None = None
        self.endpoints: dict[str, Any] = {}
        #: The child's last line (world outcome, controller events), after ``stop``.
        self.final: dict[str, Any] | None = None

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    async def start(self) -> dict[str, Any]:
        cmd = [sys.executable, "-m", "sdi_hw.cli.main", "sim", "--scenario", self.scenario]
        cmd += ["--json", "--config-out", str(self.config_path), *self.extra_args]
        if self.faults:
            cmd += ["--faults", str(self.faults)]
        log = await asyncio.to_thread(open, self.log_path, "wb")
        try:
            self.proc = await asyncio.create_subprocess_exec(
                *cmd,
                stdin=asyncio.subprocess.DEVNULL,
                stdout=asyncio.subprocess.PIPE,
                stderr=log,
                start_new_session=True,
                preexec_fn=_die_with_parent,
            )
        finally:
            log.close()
        assert self.proc.stdout is not None
        try:
            async with asyncio.timeout(SIM_START_TIMEOUT_S):
                line = await self.proc.stdout.readline()
        except TimeoutError:
            tail = self._log_tail()
            await self.stop()
            raise RunError(
                f"the simulated cell printed no endpoints within {SIM_START_TIMEOUT_S:.0f} s: "
                f"{tail}"
            ) from None
        if not line:
            await self.proc.wait()
            tail = self._log_tail()
            await self.stop()
            raise RunError(
                f"the simulated cell exited at start (code {self.proc.returncode}): {tail}"
            )
        try:
            self.endpoints = json.loads(line)
        except json.JSONDecodeError:
            await self.stop()
            raise RunError(f"the simulated cell printed {line[:200]!r}, not JSON") from None
        return self.endpoints

    def _log_tail(self, n: int = 600) -> str:
        try:
            return self.log_path.read_text(errors="replace")[-n:].strip() or "(empty log)"
        except OSError:
            return "(no log)"

    async def stop(self) -> dict[str, Any] | None:
        """SIGTERM, wait, read its last line; kill it if it does not go (idempotent)."""
        p = self.proc
        if p is None:
            return self.final
        if p.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(signal.SIGTERM)
        rest = b""
        try:
            async with asyncio.timeout(SIM_STOP_TIMEOUT_S):
                if p.stdout is not None:
                    rest = await p.stdout.read()
                await p.wait()
        except TimeoutError:
            with contextlib.suppress(ProcessLookupError):
                p.kill()
            await p.wait()
        for raw in reversed(rest.splitlines()):
            with contextlib.suppress(json.JSONDecodeError):
                obj = json.loads(raw)
                if isinstance(obj, dict) and obj.get("stopped"):
                    self.final = obj
                    break
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None
        return self.final

    async def __aenter__(self) -> SimChild:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()


# --- drivers --------------------------------------------------------------------------------


class ViewingVision:
    """The tag locator behind the executive's ``VisionPort``, for a camera on the hand.

    Before each sighting the arm goes to that body's view pose (a flange pose in the base
    frame), waits for it to settle, locates, and goes back where it was, so the executive's
    next move starts from the same place as without a view. With no view pose for a body the
    camera is assumed to see it from where the arm is.

    The camera streams only while a look is on (it starts as the arm sets off for the view and
    stops once the sighting is in): between looks nobody needs its frames, and decoding 1080p
    at 15 fps cost the host a tenth of a core for the whole run.
    """

    def __init__(
        self,
        arm: Any,
        locator: Any,
        tcp_in_flange: np.ndarray,
        views: dict,
        camera: Camera | None = None,
    ) -> None:
        self.arm, self.locator, self.camera = arm, locator, camera
        self.views = {k: pose_to_matrix(v) @ tcp_in_flange for k, v in views.items()}

    async def _look(self, name: str, locate: Callable[[], Awaitable[Any]]) -> Any:
        if self.camera is not None:
            await self.camera.start()
        try:
            view = self.views.get(name)
            if view is None:
                return await locate()
            back = np.asarray(self.arm.tcp_pose(), float).copy()
            await self.arm.move_l(matrix_to_pose(view), VIEW_SPEED_M_S, VIEW_ACCEL_M_S2)
            await asyncio.sleep(VIEW_SETTLE_S)
            seen = await locate()
        finally:
            if self.camera is not None:
                await self.camera.stop()
        await self.arm.move_l(back, VIEW_SPEED_M_S, VIEW_ACCEL_M_S2)
        return seen

    async def locate_part(self) -> Any:
        return await self._look("part", self.locator.locate_part)

    async def locate_hole(self) -> Any:
        return await self._look("hole", self.locator.locate_hole)


@dataclass
class Cell:
    """The connected drivers, as the executive's ``Devices`` (``devices``) and by name."""

    devices: Devices
    arm: Arm
    gripper: Gripper
    ft: FT300
    camera: Camera
    locator: TagLocator


async def connect_cell(
    cfg: CellConfig, views: dict[str, Any], stack: contextlib.AsyncExitStack
) -> Cell:
    """Connect every driver named by ``cfg``; ``stack`` closes them (reverse order)."""

    arm = Arm(cfg.ur)
    await arm.connect()
    stack.push_async_callback(arm.close)
    await arm.set_tcp(cfg.ur.tcp)
    await arm.set_payload(cfg.ur.payload_kg, cfg.ur.payload_cog_m)
    gripper = Gripper(cfg.gripper)
    await gripper.connect()
    stack.push_async_callback(gripper.close)
    await gripper.activate()
    ft = FT300(cfg.ft300)
    await ft.connect()
    stack.push_async_callback(ft.close)
    await ft.start_stream()
    # The locator needs the flange pose at each frame's time: from the arm's state stream.
    tcp_in_flange = pose_to_matrix(cfg.ur.tcp)
    flange_in_tcp = invert(tcp_in_flange)
    history = PoseHistory()

    def on_state(s: Any) -> None:
        with contextlib.suppress(Exception):  # a stale or repeated state: skip it
            history.add(time.monotonic(), pose_to_matrix(arm.tcp_pose()) @ flange_in_tcp)

    arm.rtde.listeners.append(on_state)
    camera = Camera(cfg.camera)
    await camera.start()
    stack.push_async_callback(camera.stop)
    locator = TagLocator(camera, flange_pose_at=history.at)
    stack.push_async_callback(locator.close)
    vision = ViewingVision(arm, locator, tcp_in_flange, views, camera)
    return Cell(devices_from_drivers(arm, gripper, ft, vision), arm, gripper, ft, camera, locator)


# --- one run --------------------------------------------------------------------------------


@dataclass
class RunOutcome:
    """What one ``sdi run`` produced."""

    summary: RunSummary
    record: Path
    report: Path | None
    #: Ground truth from the simulated cell (``SimCell.final_report``), None on hardware.
    sim: dict[str, Any] | None = None
    #: Monotonic times the run asked the executive to abort (operator, tests).
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        out = dict(asdict(self.summary))
        out["record"] = str(self.record)
        out["report"] = None if self.report is None else str(self.report)
        if self.sim is not None:
            out["inserted"] = bool(self.sim["world"]["part_inserted"])
            out["dropped"] = bool(self.sim["world"]["part_dropped"])
        return out


def cell_options() -> CellOptions:
    """The executive's cell options for ``sdi run``: a camera on the hand (see
    ``VISION_MAX_AGE_S``), a dwell before lifting a grasped part and a back-off after each
    contact guard (``sdi_hw.executive.procedure.CellOptions``; both found needed on the simulated
    cell, see ``docs/run.md``)."""

    return CellOptions(
        vision_max_age_s=VISION_MAX_AGE_S,
        vision_timeout_s=VISION_TIMEOUT_S,
        grasp_settle_s=GRASP_SETTLE_S,
        relieve_max_mm=RELIEVE_MAX_MM,
        relieve_mm_s=RELIEVE_MM_S,
    )


def check_before_anything_moves(sc: Scenario, plan: PlanLike, options: CellOptions) -> None:
    """The executive's own refusal (``ScenarioRefused``), before a device is touched."""

    check_run(sc, plan, options)


def make_plan(sc: Scenario) -> PlanLike:

    try:
        return plan_scenario(sc)
    except (ValueError, ArithmeticError) as exc:
        raise ScenarioRefused(f"scenario {sc.name}: the planner failed: {exc}") from exc


async def record_run(
    devices: Devices,
    sc: Scenario,
    plan: PlanLike,
    out_dir: Path,
    *,
    options: CellOptions,
    interactive: bool,
    on_executive: Callable[[Any], Awaitable[None]] | None = None,
    report: bool = True,
    inp: Input | None = None,
) -> tuple[RunSummary, Path, Path | None]:
    """The executive with its run record and PNG report (``sdi_hw.executive.session`` plus a hook:
    ``on_executive(ex)`` runs beside the run, e.g. a test aborting in a chosen state and
    retrying; the run is over when both the first ``run()`` and the hook are)."""

    record_path, png_path = run_paths(out_dir, sc)
    rec = RunRecorder(record_path, metadata={"scenario": sc.name})
    try:
        ex = Executive(devices, sc, plan, options=options, sink=rec)
        hook = None if on_executive is None else asyncio.create_task(on_executive(ex))
        try:
            if interactive:
                summary = await operate(ex, inp=inp)
            else:
                summary = await _straight_through(ex)
            if hook is not None:
                # The hook may go on (retries): the run is over when the hook is.
                await hook
                summary = ex.summary()
        finally:
            if hook is not None and not hook.done():
                hook.cancel()
                await asyncio.gather(hook, return_exceptions=True)
            await ex.close()
    finally:
        await asyncio.to_thread(rec.close)
    if not report:
        return summary, record_path, None
    gm = await asyncio.to_thread(scenario_grasp_map, sc)
    await asyncio.to_thread(
        render_report, record_path, png_path, grasp_map=gm, title=f"{sc.name}: {sc.title}"
    )
    return summary, record_path, png_path


#: How often the non-interactive run looks for a new state to print (s).
STATE_POLL_S = 0.1


async def _straight_through(ex: Executive) -> RunSummary:
    """No terminal: run to the end, one stderr line per state entered."""

    async def states() -> None:
        last = None
        while True:
            snap = ex.snapshot()
            if snap["state"] != last:
                last = snap["state"]
                progress(progress_line(snap))
            await asyncio.sleep(STATE_POLL_S)

    ticker = asyncio.create_task(states())
    try:
        return await ex.run()
    finally:
        ticker.cancel()
        await asyncio.gather(ticker, return_exceptions=True)


async def insert_once(
    sc: Scenario,
    *,
    out_dir: str | Path = "runs",
    config: str | Path | None = None,
    faults: str | None = None,
    interactive: bool = False,
    options: CellOptions | None = None,
    plan: PlanLike | None = None,
    on_executive: Callable[[Any], Awaitable[None]] | None = None,
    on_sim: Callable[[SimChild], None] | None = None,
    sim_args: list[str] | None = None,
    report: bool = True,
    inp: Input | None = None,
) -> RunOutcome:
    """One insertion of ``sc``: on the simulated cell (child process), or on ``config``'s
    devices. The scenario and plan are checked before any device is touched."""
    options = options or cell_options()
    if plan is None:
        plan = await asyncio.to_thread(make_plan, sc)  # the planner is CPU work: off the loop
    check_before_anything_moves(sc, plan, options)
    out = Path(out_dir)
    async with contextlib.AsyncExitStack() as stack:
        sim: SimChild | None = None
        if config is None:
            sim = SimChild(sc.name, faults=faults, extra_args=sim_args)
            stack.push_async_callback(sim.stop)
            progress(f"starting the simulated cell ({sc.name}) ...")
            endpoints = await sim.start()
            progress(f"simulated cell running (pid {sim.pid}; its log: {sim.log_path})")
            if on_sim is not None:
                on_sim(sim)
            cfg = load_cell_config(sim.config_path)
            views = endpoints.get("views", {})
        else:
            cfg = load_cell_config(config)
            views = {}
        progress("connecting the drivers ...")
        cell = await connect_cell(cfg, views, stack)
        summary, record, png = await record_run(
            cell.devices,
            sc,
            plan,
            out,
            options=options,
            interactive=interactive,
            on_executive=on_executive,
            report=report,
            inp=inp,
        )
    return RunOutcome(summary, record, png, None if sim is None else sim.final)


# --- command line ---------------------------------------------------------------------------


def add_arguments(p: argparse.ArgumentParser, name: str = "run") -> None:
    add_scenario_arguments(p)
    p.add_argument("--config", help="a cell configuration (real devices); default: simulated")
    p.add_argument("--faults", help="simulated cell only: a faults file (docs/world.md)")
    p.add_argument("--out", default="runs", help="folder for the run record and report")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")


def summary_text(outcome: RunOutcome) -> str:
    s = outcome.summary
    lines = [f"success: {'yes' if s.success else 'no'} ({s.state}, stopped in {s.stopped_in})"]
    if s.fault:
        lines.append(f"fault: {s.fault['kind']}: {s.fault['error']}")
    if outcome.sim is not None:
        w = outcome.sim["world"]
        lines.append(
            f"simulated cell: part inserted {w['part_inserted']}, dropped {w['part_dropped']}"
        )
    cyc = "-" if s.cycle_s is None else f"{s.cycle_s:.2f} s"
    reg = "-" if s.regrasp_s is None else f"{s.regrasp_s:.2f} s"
    lines.append(f"elapsed {s.elapsed_s:.1f} s, cycle (contact G → release) {cyc}, regrasp {reg}")
    lines.append("phases: " + ", ".join(f"{k} {v:.2f} s" for k, v in s.phases_s.items()))
    lines.append(f"record: {outcome.record}")
    lines.append(f"report: {outcome.report}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    sc = scenario_from_args(args)  # ConfigError (exit 1) before anything starts
    if args.faults and args.config:
        raise RunError("--faults applies to the simulated cell only (drop --config)")
    interactive = sys.stdin.isatty()
    outcome = asyncio.run(
        insert_once(
            sc, out_dir=args.out, config=args.config, faults=args.faults, interactive=interactive
        )
    )
    if args.json:
        emit_json(outcome.to_json())
    else:
        print(summary_text(outcome), flush=True)
    ok = outcome.summary.success and (outcome.sim is None or outcome.to_json()["inserted"])
    return 0 if ok else 1
