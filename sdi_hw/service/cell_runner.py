"""The service's runner over the real drivers: the ``CellRunner`` of ``sdi service``.

``cell_runner_factory`` builds it for the options: with ``--config`` the devices of the cell
file, with ``--sim`` those of a simulated cell started as the service's child (``SimHost``; a
``start`` for another scenario, or after a run, rebuilds it). Entering the factory tries every
device (``CellLinks``: one that is down shows as down and is tried again); nothing moves until
a ``start``. Each run is one ``session.prepare`` + ``session.run_checked`` recorded into the
service's records folder (``ServiceRun``), one at a time. The contract it keeps is
``sdi_hw.service.runner``'s: ``abort`` writes the arm's stop before its first ``await`` (then
the executive's own abort: the gripper's hold, the retreat where safe) and returns once the
control program took the stop; ``retry`` resumes in the same run; every refusal says why and
what to do.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import AsyncIterator

from sdi_hw.config.cell import load_cell_config
from sdi_hw.config.commissioning import flange_views
from sdi_hw.config.task import load_scenario
from sdi_hw.drivers.ur.errors import CommandPreempted, URError
from sdi_hw.drivers.ur.program_client import ACK_TIMEOUT_S
from sdi_hw.errors import SdiError
from sdi_hw.executive.health import SHARED_HOST
from sdi_hw.executive.options import CellOptions, run_options
from sdi_hw.executive.report_job import draw_report_apart
from sdi_hw.executive.session import prepare, run_checked, run_paths
from sdi_hw.logs import event
from sdi_hw.record.calibrations import calibration_metadata
from sdi_hw.service.errors import Refused, ServiceError
from sdi_hw.service.links import DEVICES, RETRY_S, CellLinks
from sdi_hw.service.protocol import Start
from sdi_hw.service.recovery import ready_arm, recover_arm, refuse_away_from_home
from sdi_hw.service.runner import ServiceOptions
from sdi_hw.service.scenario import scenario_for
from sdi_hw.service.service_run import ServiceRun
from sdi_hw.service.sim_host import SimHost
from sdi_hw.service.status import CellStatus, DeviceHealth, RunInfo

log = logging.getLogger(__name__)

#: Updates while a run goes (the live progress line), and how often the links are looked at
#: between runs for a change to report (s).
PROGRESS_S = 0.1
HEALTH_S = 1.0
#: Finished runs kept for ``status``.
LAST_RUNS = 10
#: An arm whose TCP moves or turns faster than this is moving (m/s, rad/s: a tilt turns the
#: tool about the contact G, a few cm from the TCP).
MOVING_M_S = 0.002
MOVING_RAD_S = 0.01
#: How long the executive may take to leave the phase after the abort (s).
ABORT_STATE_S = 1.0


class CellServiceRunner:
    """The cell as ``sdi service`` drives it (see the module)."""

    def __init__(self, options: ServiceOptions) -> None:
        self.options = options
        self.sim = SimHost(options.records_dir, options.rt_priority) if options.sim else None
        self.links: CellLinks | None = None
        self.cell_options: CellOptions = run_options()
        self.scenario = "card"
        self.run: ServiceRun | None = None
        self.last_runs: list[RunInfo] = []
        self._count = 0
        self._activity: str | None = None
        self._cancel: str | None = None
        self._closing = False
        self._down_why = "not connected yet"
        self._changed = asyncio.Event()
        self._turn = asyncio.Lock()

    # --- life -----------------------------------------------------------------------------

    async def open(self) -> None:
        """Try every device (with ``--sim``: start the simulated cell first)."""
        if self.sim is not None:
            name = self.options.scenario or self.scenario
            load_scenario(name)  # a bad name is the command line's error: ConfigError
            await self._build(name)
            return
        assert self.options.config is not None
        cfg = load_cell_config(self.options.config)
        self.scenario, self.cell_options = cfg.scenario, run_options(cfg.executive)
        self.links = CellLinks(cfg, flange_views(cfg.poses))
        await self.links.open()

    async def _build(self, scenario: str) -> None:
        """(Re)start the simulated cell for ``scenario`` and connect to it."""
        assert self.sim is not None
        if self.links is not None:
            links, self.links = self.links, None
            await links.close()
        self.scenario = scenario
        try:
            cfg, views = await self.sim.start(scenario)
        except SdiError as exc:
            await self.sim.stop()
            self._down_why = f"the simulated cell ({scenario}) did not start: {exc}"
            event(log, "simulated cell failed", level=logging.ERROR, why=exc)
            return
        self.cell_options = run_options(cfg.executive)
        self.links = CellLinks(cfg, views, limits=SHARED_HOST)  # shares this host's cores
        await self.links.open()

    async def close(self) -> None:
        """A run still going is aborted and finished (its record closed with its summary, no
        report drawn); then the devices and the simulated cell are closed."""
        self._closing = True
        self._cancel = "the service is stopping"
        run = self.run
        if run is not None and run.going:
            with contextlib.suppress(SdiError):
                await self.abort("the service is stopping")
        async with self._turn:  # a start being prepared gives up at its next step
            if run is not None and run.task is not None and not run.task.done():
                run.close()
                await asyncio.gather(run.task, return_exceptions=True)
            if self.links is not None:
                await self.links.close()
            if self.sim is not None:
                await self.sim.stop()

    # --- CellRunner: status -----------------------------------------------------------------

    def status(self) -> CellStatus:
        devices = self._devices()
        return CellStatus(
            state=self._state(devices),
            cell=self._cell(),
            run=None if self.run is None else self._run_info(self.run),
            devices=devices,
            last_runs=list(self.last_runs),
        )

    def _cell(self) -> str:
        if self.sim is not None:
            return f"sim:{self.scenario}"
        return str(self.options.config)

    def _devices(self) -> list[DeviceHealth]:
        if self.links is None:
            return [DeviceHealth(name=n, connected=False, detail=self._down_why) for n in DEVICES]
        return self.links.health()

    def _state(self, devices: list[DeviceHealth]) -> str:
        if self._activity is not None:
            return self._activity
        arm = None if self.links is None else self.links.arm
        if arm is not None and arm.emergency_stopped.is_set():
            return "emergency stop"
        if arm is not None and arm.protective_stopped.is_set():
            return "protective stop"
        run = self.run
        if run is not None and run.going:
            return "running"
        if run is not None and not run.over and run.state in ("aborted", "fault"):
            return "stopped"
        if not all(d.connected for d in devices):
            return "down"
        return "idle"

    def _run_info(self, run: ServiceRun) -> RunInfo:
        links = self.links
        arm_word = None if links is None else arm_state(links, run.stopping)
        ft = None if links is None else links.ft
        w = None if ft is None or ft.latest is None else ft.latest
        wrench = None if w is None else [round(float(v), 3) for v in (*w.force, *w.torque)]
        return run.info(arm_word, wrench)

    async def updates(self) -> AsyncIterator[CellStatus]:
        last: tuple[object, ...] | None = None
        while True:
            going = self.run is not None and self.run.going
            changed = True
            try:
                async with asyncio.timeout(PROGRESS_S if going else HEALTH_S):
                    await self._changed.wait()
            except TimeoutError:
                changed = False
            self._changed.clear()
            status = self.status()
            key = _key(status)
            if changed or going or key != last:
                last = key
                yield status

    def _publish(self) -> None:
        self._changed.set()

    # --- CellRunner: start ------------------------------------------------------------------

    async def start(self, request: Start) -> str:
        async with self._turn:
            self._refuse_closing("start")
            run = self.run
            if run is not None and run.going:
                raise Refused(
                    f"start refused: run {run.id} is still going ({run.state}); abort it first "
                    "(`sdi abort`)"
                )
            sc = scenario_for(request, self.scenario)
            if self.sim is None:
                await self._ready("start")  # before planning: a device down is the news
            self._cancel = None
            try:
                self._activity = "preparing"
                self._publish()
                checked = await prepare(sc, options=self.cell_options)
                self._check_cancel()
                if run is not None and not run.over:  # an aborted run waiting: it ends here
                    run.close()
                    await asyncio.gather(run.task or asyncio.sleep(0), return_exceptions=True)
                if self.sim is not None and not self.sim.fresh_for(sc.name):
                    self._activity = f"rebuilding the simulated cell for {sc.name}"
                    self._publish()
                    await self._build(sc.name)
                    self._check_cancel()
                links = await self._ready("start")
                assert links.arm is not None
                refuse_away_from_home(links.arm, links.cfg.ur.tcp, links.cfg.poses)
                try:
                    await links.full_rate()
                    self._check_cancel()
                except BaseException:
                    with contextlib.suppress(Exception):  # back to idle, whatever failed
                        await links.idle_rate()
                    raise
            finally:
                self._activity = None
                self._publish()
            self._count += 1
            record, report = run_paths(self.options.records_dir, sc)
            new = ServiceRun(
                f"r{self._count}",
                checked,
                record,
                report,
                on_change=self._publish,
                full_rate=links.full_rate,
                idle_rate=links.idle_rate,
            )
            self.run = new
            if self.sim is not None:
                self.sim.used = True
            new.task = asyncio.create_task(self._drive(new, links), name=f"run {new.id}")
            event(log, "run accepted", run=new.id, scenario=sc.name, record=record)
            self._publish()
            return new.id

    async def _drive(self, run: ServiceRun, links: CellLinks) -> None:
        """The run from its acceptance to its end (all its attempts), then its report."""
        try:
            async with contextlib.AsyncExitStack() as stack:
                devices = links.run_devices(stack)
                done = await run_checked(
                    devices,
                    run.checked,
                    self.options.records_dir,
                    interactive=False,
                    quiet=True,
                    report=False,
                    also=run,
                    on_executive=run.hook,
                    paths=(run.record, run.report_path),
                    metadata=calibration_metadata(links.cfg.calibration),
                )
            run.summary = done.summary
        except Exception as exc:  # outside the executive (the record, a driver): the run fails
            run.error = f"{type(exc).__name__}: {exc}"
            event(log, "run failed", level=logging.ERROR, run=run.id, why=run.error)
            with contextlib.suppress(Exception):
                await links.idle_rate()
        self._publish()
        if run.summary is not None and not self._closing:
            try:
                run.report = await draw_report_apart(
                    run.checked.scenario, run.record, run.report_path
                )
            except Exception as exc:  # the record stands; the picture is a convenience
                event(log, "report failed", level=logging.WARNING, run=run.id, why=exc)
        self.last_runs = [self._run_info(run), *self.last_runs][:LAST_RUNS]
        event(log, "run over", run=run.id, state=run.state, record=run.record)
        self._publish()

    # --- CellRunner: abort, retry, recover --------------------------------------------------

    async def abort(self, reason: str = "operator") -> None:
        run = self.run
        if self._activity == "preparing" or (self._activity or "").startswith("rebuilding"):
            self._cancel = f"an abort came while the run was being prepared ({reason})"
            return
        if run is None or not run.going:
            raise Refused(f"abort refused: no run is going ({self._what_runs()})")
        arm = None if self.links is None else self.links.arm
        seq, err = None, None
        if arm is not None:
            try:
                seq = arm.stop_now(run.ex.stop_decel_m_s2() if run.ex else None)  # no await before
            except URError as exc:
                err = exc
        run.abort(reason)
        self._publish()
        if arm is not None and seq is not None:
            try:
                await arm.program.wait_seq(seq, ACK_TIMEOUT_S, done=False)
            except CommandPreempted:
                pass  # a later command took it: the executive's own stop
            except URError as exc:
                event(log, "stop not confirmed", level=logging.WARNING, run=run.id, why=exc)
        await run.wait_stopped_state(ABORT_STATE_S)
        if arm is None or err is not None:
            raise ServiceError(
                f"the arm's link is down ({err or 'not connected'}), so no stop could be sent; "
                "the control program's heartbeat watchdog stops the arm once the PC is silent. "
                "Use the e-stop if in doubt"
            )

    async def retry(self) -> str:
        async with self._turn:
            self._refuse_closing("retry")
            run = self.run
            if run is None:
                raise Refused(
                    "retry refused: no run yet; retry follows an abort or a fault "
                    "(`sdi start` starts one)"
                )
            if run.going:
                raise Refused(f"retry refused: run {run.id} is still going ({run.state})")
            if run.over or run.state not in ("aborted", "fault"):
                raise Refused(
                    f"retry refused: run {run.id} ended {run.state}; `sdi start` starts a new one"
                )
            await self._ready("retry")
            await run.retry()
            self._publish()
            return run.id

    async def recover(self) -> None:
        async with self._turn:
            self._refuse_closing("recover")
            run = self.run
            if run is not None and run.going:
                raise Refused(
                    f"recover refused: run {run.id} is going ({run.state}); abort it first"
                )
            arm = None if self.links is None else self.links.arm
            if arm is None:
                raise Refused(
                    "recover refused: the arm is not connected; the service tries it every "
                    f"{RETRY_S:g} s (`sdi status` says why it is down)"
                )
            self._activity = "recovering"
            self._publish()
            try:
                await recover_arm(arm)
            finally:
                self._activity = None
                self._publish()

    # --- helpers --------------------------------------------------------------------------

    async def _ready(self, op: str) -> CellLinks:
        """Every device up and the arm free to move (its program restarted if it stopped);
        else ``Refused`` naming what and what to do."""
        links = self.links
        down = [d for d in self._devices() if not d.connected]
        if links is None or down:
            what = "; ".join(f"{d.name} is down ({d.detail or 'no answer'})" for d in down)
            raise Refused(
                f"{op} refused: {what}. The service tries again every {RETRY_S:g} s: check the "
                "cables, power and addresses; `sdi status` shows the links"
            )
        assert links.arm is not None
        await ready_arm(links.arm, op)
        return links

    def _what_runs(self) -> str:
        run = self.run
        if run is None:
            return "the cell is idle"
        if not run.over and run.state in ("aborted", "fault"):
            return f"run {run.id} is {run.state}: `sdi retry` resumes it, `sdi start` starts anew"
        return f"run {run.id} ended {run.state}"

    def _refuse_closing(self, op: str) -> None:
        if self._closing:
            raise Refused(f"{op} refused: the service is stopping")

    def _check_cancel(self) -> None:
        if self._cancel is not None:
            raise Refused(f"start refused: {self._cancel}; nothing moved")


def arm_state(links: CellLinks, stopping: bool) -> str:
    """What the arm reports: ``moving``, ``stopping``, ``stopped``, a safety stop, ``down``."""
    arm = links.arm
    s = None if arm is None else arm.rtde.latest
    if arm is None or s is None:
        return "down"
    if arm.emergency_stopped.is_set():
        return "emergency stop"
    if arm.protective_stopped.is_set():
        return "protective stop"
    vx, vy, vz, wx, wy, wz = s.vector("actual_TCP_speed")[:6]
    linear, angular = math.hypot(vx, vy, vz), math.hypot(wx, wy, wz)
    if linear > MOVING_M_S or angular > MOVING_RAD_S:
        return "stopping" if stopping else "moving"
    return "stopped"


def _key(cell: CellStatus) -> tuple[object, ...]:
    run = cell.run
    return (
        cell.state,
        None if run is None else (run.id, run.state, run.attempt, run.arm),
        tuple((d.name, d.connected) for d in cell.devices),
    )


@contextlib.asynccontextmanager
async def cell_runner_factory(options: ServiceOptions) -> AsyncIterator[CellServiceRunner]:
    """``sdi service``'s ``RunnerFactory``: entering tries every device, leaving closes all."""
    runner = CellServiceRunner(options)
    try:
        await runner.open()
        yield runner
    finally:
        await runner.close()
