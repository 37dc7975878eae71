"""``ScriptedRunner``: a ``CellRunner`` double for the service's tests — no devices, a run that
steps through the procedure's states on a timer.

Run as a module it is ``sdi service`` with this double behind it (the real process code: lock,
socket, systemd, signals), for tests that need a service in a process of its own::

    python -m doubles.service_runner --sim --socket /tmp/x.sock

Scenario names pick a behaviour (anything else is validated as a real scenario and runs
straight through):

- ``hold``: the first attempt stops in ``tilt`` and waits there until aborted;
- ``protective``: the first attempt faults in ``tilt`` with a protective stop; ``retry`` is
  refused until ``recover``;
- ``stall``: blocks the event loop (``time.sleep``) for ``STALL_S`` on acceptance;
- ``flood``: publishes large updates every ``FLOOD_PERIOD_S`` for ``FLOOD_S``, then finishes;
- ``slow-stop``: like ``hold``, but its abort takes ``SLOW_STOP_S`` after sending the stop.

Every abort logs ``stop sent`` (logger ``doubles.service_runner``) before its first await.

``--sim --scenario down:ft300`` starts the double with that device down; ``--sim --scenario
never-ready`` never finishes trying its devices (until a signal).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import logging
import sys
import time
from collections.abc import AsyncIterator, Sequence
from pathlib import Path

from sdi_hw.service.errors import Refused
from sdi_hw.service.protocol import Start
from sdi_hw.service.runner import ServiceOptions
from sdi_hw.service.scenario import scenario_for
from sdi_hw.service.status import CellStatus, DeviceHealth, RunInfo

#: The procedure's states, as the executive names them (spelled out here: the double does not
#: depend on the executive, whose modules are being restructured).
STATES = tuple(
    "locate_part grasp locate_hole approach contact_g tilt regrasp tilt2 tuck release".split()
)
BEHAVIOURS = ("hold", "protective", "stall", "flood", "slow-stop")
SLOW_STOP_S = 30.0
STALL_S = 1.0
FLOOD_S = 1.5
FLOOD_PERIOD_S = 0.01
DEVICES = ("arm", "gripper", "ft300", "camera")

log = logging.getLogger("doubles.service_runner")


class ScriptedRunner:
    """The double (see the module): ``step_s`` per state."""

    def __init__(
        self,
        records_dir: Path,
        *,
        step_s: float = 0.02,
        down: Sequence[str] = (),
        cell: str = "double",
    ) -> None:
        self.records_dir = Path(records_dir)
        self.step_s = step_s
        self.devices = [
            DeviceHealth(
                name=n,
                connected=n not in down,
                sample_age_s=0.002 if n not in down else None,
                detail="not found" if n in down else "",
            )
            for n in DEVICES
        ]
        self.cell = cell
        self.run: RunInfo | None = None
        self.last_runs: list[RunInfo] = []
        self.protective = False
        self.aborts = 0
        self._task: asyncio.Task[None] | None = None
        self._changed = asyncio.Event()
        self._count = 0
        self._extra: list[RunInfo] = []  # padding for ``flood``

    # --- CellRunner -----------------------------------------------------------------------

    def status(self) -> CellStatus:
        if self.protective:
            state = "protective stop"
        elif self._task is not None and not self._task.done():
            state = "running"
        elif self.run is not None and self.run.state in ("aborted", "fault"):
            state = "stopped"
        else:
            state = "idle"
        return CellStatus(
            state=state,
            cell=self.cell,
            run=None if self.run is None else RunInfo(**_fields(self.run)),
            devices=list(self.devices),
            last_runs=self.last_runs[:10] + self._extra,
        )

    async def start(self, request: Start) -> str:
        if self._running():
            assert self.run is not None
            raise Refused(
                f"start refused: run {self.run.id} is still going ({self.run.state}); "
                "abort it first (`sdi abort`)"
            )
        name = request.scenario or "card"
        if name not in BEHAVIOURS:
            scenario_for(request, "card")  # ConfigError for a bad name or value
        self._count += 1
        self.run = RunInfo(id=f"r{self._count}", scenario=name, state="idle", arm="idle")
        if name == "stall":
            time.sleep(STALL_S)  # noqa: ASYNC251 - the loop that runs the cell, stuck on purpose
        self._go(0)
        return self.run.id

    async def abort(self, reason: str = "operator") -> None:
        if not self._running():
            raise Refused("abort refused: no run is going (the cell is idle)")
        assert self.run is not None and self._task is not None
        self.run.arm = "stopping"  # "the stop" is sent before the first await
        self.aborts += 1
        log.info("stop sent run=%s state=%s", self.run.id, self.run.state)
        if self.run.scenario == "slow-stop":
            await asyncio.sleep(SLOW_STOP_S)
        self._task.cancel()
        await asyncio.gather(self._task, return_exceptions=True)
        self._end("aborted", reason=reason, stopped_in=self.run.state)

    async def retry(self) -> str:
        run = self.run
        if run is None or run.state not in ("aborted", "fault"):
            what = "no run yet" if run is None else f"run {run.id} is {run.state}"
            raise Refused(f"retry refused: {what}; retry follows an abort or a fault")
        if self.protective:
            raise Refused(
                "retry refused: a protective stop holds the arm; clear it on the pendant, "
                "then `sdi recover`"
            )
        resume = STATES.index("approach") if run.stopped_in in STATES[3:6] else 0
        self.last_runs = [r for r in self.last_runs if r.id != run.id]
        run.attempt += 1
        run.state, run.stopped_in, run.reason, run.success = "retry", None, None, None
        self._go(resume)
        return run.id

    async def recover(self) -> None:
        if not self.protective:
            raise Refused("recover refused: the arm is not protective-stopped; nothing to do")
        await asyncio.sleep(self.step_s)
        self.protective = False
        if self.run is not None:
            self.run.arm = "idle"
        self._publish()

    async def updates(self) -> AsyncIterator[CellStatus]:
        while True:
            await self._changed.wait()
            self._changed.clear()
            yield self.status()

    # --- the scripted run -----------------------------------------------------------------

    def _running(self) -> bool:
        return self._task is not None and not self._task.done()

    def _go(self, first: int) -> None:
        assert self.run is not None
        self._task = asyncio.create_task(self._steps(self.run, first))
        self._publish()

    async def _steps(self, run: RunInfo, first: int) -> None:
        run.arm = "moving"
        t0 = time.monotonic() - run.elapsed_s
        for i, state in enumerate(STATES[first:], first):
            run.state = state
            run.theta_deg, run.psi_deg = 90.0 - 5.0 * i, 2.0 * i
            run.wrench = [0.1 * i, -0.2, 1.5 * i, 0.0, 0.01, 0.0]
            run.elapsed_s = time.monotonic() - t0
            self._publish()
            if state == "tilt" and run.attempt == 1:
                if run.scenario in ("hold", "slow-stop"):
                    await asyncio.Event().wait()  # until aborted
                if run.scenario == "protective":
                    self.protective = True
                    run.arm = "protective stop"
                    self._end("fault", reason="ArmSafetyStop: protective stop", stopped_in=state)
                    return
            if run.scenario == "flood" and state == "approach":
                await self._flood()
            await asyncio.sleep(self.step_s)
        run.arm = "idle"
        self._end("done")

    async def _flood(self) -> None:
        assert self.run is not None
        self._extra = [RunInfo(id=f"pad{i}", scenario="x" * 200, state="done") for i in range(40)]
        end = time.monotonic() + FLOOD_S
        while time.monotonic() < end:
            self.run.elapsed_s += FLOOD_PERIOD_S
            self._publish()
            await asyncio.sleep(FLOOD_PERIOD_S)
        self._extra = []

    def _end(self, state: str, reason: str | None = None, stopped_in: str | None = None) -> None:
        run = self.run
        assert run is not None
        run.state, run.reason, run.stopped_in = state, reason, stopped_in
        run.success = state == "done"
        if state == "aborted":
            run.arm = "stopped"
        record = self.records_dir / f"{run.id}-{run.scenario}.json"
        summary = {"summary": {"state": state, "stopped_in": stopped_in, "attempts": run.attempt}}
        record.write_text(json.dumps(summary))
        run.record = str(record)
        self.last_runs.insert(0, RunInfo(**_fields(run)))
        self._publish()

    def _publish(self) -> None:
        self._changed.set()

    async def close(self) -> None:
        """On the service's exit: a run still going is aborted and its record written."""
        if self._running():
            await self.abort()


def _fields(run: RunInfo) -> dict[str, object]:
    return {f: getattr(run, f) for f in run.__struct_fields__}


@contextlib.asynccontextmanager
async def scripted_factory(options: ServiceOptions) -> AsyncIterator[ScriptedRunner]:
    """A ``RunnerFactory``: ``--sim --scenario down:NAME`` starts with device NAME down."""
    if options.scenario == "never-ready":
        await asyncio.Event().wait()
    down = []
    if options.scenario and options.scenario.startswith("down:"):
        down = options.scenario.removeprefix("down:").split(",")
    runner = ScriptedRunner(options.records_dir, down=down, cell="sim:double")
    await asyncio.sleep(0.01)  # "trying every device"
    try:
        yield runner
    finally:
        await runner.close()


def main(argv: Sequence[str] | None = None) -> int:
    """``sdi service`` with ``scripted_factory``."""
    from sdi_hw.cli import service
    from sdi_hw.errors import SdiError

    parser = argparse.ArgumentParser(prog="sdi service (scripted double)")
    service.add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return service.run(args, factory=scripted_factory)
    except SdiError as exc:
        print(f"sdi service: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
