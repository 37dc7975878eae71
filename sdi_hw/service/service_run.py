"""One run of the service: its executive once made, its attempts, and what ``status`` shows.

The run is one ``sdi_hw.executive.session.run_checked`` (one record for all its attempts);
``ServiceRun`` is both its ``on_executive`` hook and a sink of every record message (``also``),
which is how the service follows the executive without polling: ``/executive/state`` is a
change of state, ``/executive/summary`` the end of an attempt. After an abort or a fault the
hook keeps the run (and its record) open, waiting: ``retry`` goes on in the same executive
(same run id, attempt + 1), ``close`` ends the run as it stands (a new ``start``, or the
service stopping).
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from sdi_hw.executive.checks import CheckedRun
from sdi_hw.executive.errors import ExecutiveError
from sdi_hw.executive.machine import Executive, RunSummary
from sdi_hw.executive.procedure import PHASES
from sdi_hw.service.errors import Refused
from sdi_hw.service.status import RunInfo

#: The executive's states in which a run goes (an abort applies).
GOING = frozenset({*PHASES, "retry"})
#: The executive's states a run ends in (until a retry).
ENDINGS = frozenset({"done", "aborted", "fault", "unverified"})
#: The endings a retry does not follow (``unverified``: the part was let go; the operator looks).
FINAL = frozenset({"done", "unverified"})
#: A retry is accepted (the executive in ``retry``) within this, or refused (s).
ACCEPT_TIMEOUT_S = 10.0


class ServiceRun:
    """A run from its acceptance to its end (``task``: the run_checked around it)."""

    def __init__(
        self,
        run_id: str,
        checked: CheckedRun,
        record: Path,
        report: Path,
        *,
        on_change: Callable[[], None],
        full_rate: Callable[[], Awaitable[None]],
        idle_rate: Callable[[], Awaitable[None]],
    ) -> None:
        self.id = run_id
        self.checked = checked
        self.scenario = checked.scenario.name
        self.record, self.report_path = record, report
        self.ex: Executive | None = None
        self.attempt = 1
        #: The abort's reason (this attempt), and whether a stop was sent for it.
        self.reason: str | None = None
        self.stopping = False
        #: Set when the run is over: its summary, or what failed around the executive.
        self.summary: RunSummary | None = None
        self.error: str | None = None
        self.report: Path | None = None
        self.task: asyncio.Task[None] | None = None
        self.attempt_over = asyncio.Event()
        self.changed = asyncio.Event()
        self._ended: dict[str, Any] | None = None  # the last attempt's summary, as recorded
        self._commands: asyncio.Queue[str] = asyncio.Queue()
        self._accepted: asyncio.Future[None] | None = None
        self._pending_abort: str | None = None
        self._angles: tuple[float, float] | None = None
        self._on_change = on_change
        self._full_rate, self._idle_rate = full_rate, idle_rate
        self._t0 = time.monotonic()

    # --- what it is -----------------------------------------------------------------------

    @property
    def state(self) -> str:
        if self.summary is not None:
            return self.summary.state
        if self.error is not None:
            return "fault"
        if self.ex is None:
            return "idle"
        if self.ex.state in FINAL:
            # Over, its record still closing: it has ended once the record is complete (a
            # client of `--wait` reads it at once), so until then it is in its last phase.
            return PHASES[-1]
        return self.ex.state

    @property
    def going(self) -> bool:
        """The arm may move for it: an attempt is under way (or about to be)."""
        if self.task is None or self.task.done():
            return False
        return self.ex is None or self.ex.state in GOING or self.ex.state == "idle"

    @property
    def over(self) -> bool:
        return self.task is not None and self.task.done()

    def info(self, arm: str | None = None, wrench: list[float] | None = None) -> RunInfo:
        """The run as ``status`` shows it (``arm``, ``wrench``: the live readings)."""
        ex, state = self.ex, self.state
        out = RunInfo(id=self.id, scenario=self.scenario, state=state, attempt=self.attempt)
        out.record = str(self.record)
        out.report = None if self.report is None else str(self.report)
        out.arm, out.wrench = arm, wrench
        if ex is not None:
            angles = self._angles if state in ("aborted", "fault") else None
            theta, psi = angles or ex.proc.progress.angles(time.monotonic())
            out.theta_deg, out.psi_deg = theta, psi
        if ex is not None and state not in ENDINGS:
            out.elapsed_s = round(ex.snapshot()["elapsed_s"], 3)
            return out
        ended = self._ended
        if ended is None and ex is not None:  # the attempt's end is being handled
            ended = asdict(ex.summary())
        if ended is not None:
            out.elapsed_s = round(ended["elapsed_s"], 3)
            out.stopped_in = ended["stopped_in"]
            fault, verdict = ended.get("fault"), ended.get("verdict")
            out.reason = self.reason if fault is None else f"{fault['kind']}: {fault['error']}"
            if state == "unverified" and verdict is not None:
                out.reason = f"not confirmed in its pocket: {verdict['reason']}"
            out.success = state == "done"
        elif self.error is not None:
            out.elapsed_s = round(time.monotonic() - self._t0, 3)
            out.reason, out.success = self.error, False
        return out

    # --- the sink (every record message of the run) ------------------------------------------

    def write(self, topic: str, payload: dict[str, Any], log_time_ns: int | None = None) -> None:
        if topic == "/executive/state":
            if payload.get("to") in ("aborted", "fault") and self.ex is not None:
                # Where it stopped (the progress line would run on to its segment's end).
                self._angles = self.ex.proc.progress.angles(time.monotonic())
            elif payload.get("to") == "retry":  # the retry is taken: a new attempt from now
                self.attempt += 1
                self._ended = None
                self.reason, self.stopping = None, False
                if self._accepted is not None and not self._accepted.done():
                    self._accepted.set_result(None)
        elif topic == "/executive/summary":
            self._ended = payload
            self.attempt_over.set()
        else:
            return
        self.changed.set()
        self._on_change()

    # --- the hook (beside the executive, for the whole run) ---------------------------------

    async def hook(self, ex: Executive) -> None:
        self.ex = ex
        self._on_change()
        if self._pending_abort is not None:  # an abort came before the executive was made
            await ex.request_abort(self._pending_abort)
        while True:
            await self.attempt_over.wait()
            await self._idle_rate()
            if ex.state in FINAL:
                return
            command = await self._commands.get()
            if command == "close":
                return
            await self._retry(ex)

    async def _retry(self, ex: Executive) -> None:
        accepted = self._accepted
        try:
            await self._full_rate()
            self.attempt_over.clear()
            await ex.request_retry()
        except ExecutiveError as exc:
            self.attempt_over.set()
            if accepted is not None and not accepted.done():
                accepted.set_exception(Refused(f"retry refused: {exc}"))
        except Exception as exc:  # a device failed as the rates came back: no retry
            self.attempt_over.set()
            if accepted is not None and not accepted.done():
                accepted.set_exception(exc)

    # --- the runner's verbs -----------------------------------------------------------------

    def abort(self, reason: str) -> asyncio.Task[bool] | None:
        """The executive's abort (its stop, the gripper's hold, the retreat where safe), as a
        task; the caller has sent its own stop already."""
        self.reason, self.stopping = reason, True
        if self.ex is None:
            self._pending_abort = reason
            return None
        return asyncio.create_task(self.ex.request_abort(reason), name=f"abort {self.id}")

    async def wait_stopped_state(self, timeout_s: float) -> None:
        """Until the executive has left the phase (in ``aborted``), or ``timeout_s``."""
        try:
            async with asyncio.timeout(timeout_s):
                while self.ex is None or self.ex.state in GOING:
                    self.changed.clear()
                    await self.changed.wait()
        except TimeoutError:
            pass

    async def retry(self) -> None:
        """Resume after an abort or a fault; returns once the executive took the retry."""
        await self.attempt_over.wait()  # the abort's handling (stop, hold, retreat) is done
        self._accepted = asyncio.get_running_loop().create_future()
        self._commands.put_nowait("retry")
        try:
            async with asyncio.timeout(ACCEPT_TIMEOUT_S):
                await self._accepted
        except TimeoutError:
            raise Refused(
                f"retry refused: run {self.id} did not resume within {ACCEPT_TIMEOUT_S:g} s"
            ) from None

    def close(self) -> None:
        """End the run as it stands once its attempt is over (its record closes)."""
        self._commands.put_nowait("close")
