"""The insertion as a ``transitions`` asyncio state machine, with abort, fault and retry.

``AsyncMachine(queued=False, auto_transitions=False)``: unqueued so that ``abort`` (a transition
that passes its guards) cancels the running phase at once; every phase is an ``AsyncTimeout``
state whose work runs in its ``on_enter`` callback (its deadline counted at full speed:
``slider_time.SliderTimeout``). A small runner loop fires the next trigger
when a phase returns (no trigger chains inside callbacks). Never wrap a trigger in
``asyncio.timeout``: transitions 0.9.3 swallows outside cancellation (the trigger returns False,
see ``tests/test_executive_transitions_lib.py``), so the runner treats a trigger that returned
without an outcome as an abort. The states, transitions and deadlines are
``sdi_hw.executive.states``'.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from transitions.extensions.asyncio import AsyncMachine
from transitions.extensions.states import add_state_features

from sdi_hw.config.task import Scenario
from sdi_hw.executive.checks import CheckedRun, checked_run
from sdi_hw.executive.errors import ArmSafetyStop, ExecutiveError, Fault, StepTimeout
from sdi_hw.executive.health import HealthWatcher, part_min_width_mm
from sdi_hw.executive.options import CellOptions
from sdi_hw.executive.ports import Devices, PlanLike, RunView, force_norm_n, slowed_by
from sdi_hw.executive.procedure import PHASES, Procedure
from sdi_hw.executive.slider_time import SliderTimeout
from sdi_hw.executive.states import (
    RESUME_FROM,
    RETREAT_SAFE,
    default_deadlines,
    machine_definition,
)
from sdi_hw.executive.telemetry import NullSink, RecordSink, logged, tap_pose, tap_wrench

#: Deadline for the arm to take a stop command during abort/fault handling. The arm must be
#: decelerating within 50 ms (the issue's figure); the command itself is one mailbox write,
#: so 0.5 s only fires when the driver's link is gone.
STOP_DEADLINE_S = 0.5
#: Deadline for the gripper's hold (a Modbus write) during abort/fault handling.
HOLD_DEADLINE_S = 1.0
#: Deadline for the retreat after an abort where it is safe (a 40 mm move).
RETREAT_DEADLINE_S = 10.0
#: How long the runner waits for abort/fault handling to finish before it reports anyway.
SETTLE_DEADLINE_S = STOP_DEADLINE_S + HOLD_DEADLINE_S + RETREAT_DEADLINE_S + 1.0


@add_state_features(SliderTimeout)
class _Machine(AsyncMachine):
    pass


@dataclass
class RunSummary:
    """The outcome of a run, as the CLI prints it (``--json``: ``asdict``)."""

    success: bool
    state: str
    stopped_in: str | None
    fault: dict[str, Any] | None
    elapsed_s: float
    cycle_s: float | None
    regrasp_s: float | None
    phases_s: dict[str, float] = field(default_factory=dict)
    attempts: int = 1
    #: The last look's verdict (``placed.Verdict.to_dict``: confirmed, reason, measured);
    #: None when the run did not get that far.
    verdict: dict[str, Any] | None = None


class Executive:
    """One insertion: the state machine's model, its runner, and the operator's verbs.

    ``Executive(devices, scenario, plan=None, ...)`` plans (when ``plan`` is None) and checks
    the run before anything moves (``checked_run``); ``Executive.for_run`` takes a run that was
    checked already (``sdi_hw.executive.session``: before it connects anything)."""

    # The machine adds the triggers to the model (``machine_definition``).
    start: Callable[[], Awaitable[bool]]
    next: Callable[[], Awaitable[bool]]
    fail: Callable[[], Awaitable[bool]]
    abort: Callable[[], Awaitable[bool]]
    retry: Callable[[], Awaitable[bool]]
    resume: Callable[[], Awaitable[bool]]

    def __init__(
        self,
        devices: Devices,
        scenario: Scenario,
        plan: PlanLike | None = None,
        *,
        options: CellOptions | None = None,
        sink: RecordSink | None = None,
        deadlines_s: dict[str, float] | None = None,
    ) -> None:
        self._setup(devices, checked_run(scenario, plan, options), sink, deadlines_s)

    @classmethod
    def for_run(
        cls,
        devices: Devices,
        run: CheckedRun,
        *,
        sink: RecordSink | None = None,
        deadlines_s: dict[str, float] | None = None,
    ) -> Executive:
        """The executive of a run ``checked_run`` accepted (it is not checked again)."""
        ex = cls.__new__(cls)
        ex._setup(devices, run, sink, deadlines_s)
        return ex

    def _setup(
        self,
        devices: Devices,
        run: CheckedRun,
        sink: RecordSink | None,
        deadlines_s: dict[str, float] | None,
    ) -> None:
        scenario, plan, opt = run.scenario, run.plan, run.options
        self.sink: RecordSink = sink or NullSink()
        self.raw_devices = devices
        self.devices = logged(devices, self.sink)
        self.scenario, self.plan, self.options = scenario, plan, opt
        self.proc = Procedure(self.devices, scenario, plan, opt, self.sink)
        deadlines = {**default_deadlines(scenario, opt), **(deadlines_s or {})}
        states, trans = machine_definition(deadlines)  # at full speed (``SliderTimeout``)
        self.machine = _Machine(
            model=self,
            states=states,
            transitions=trans,
            initial="idle",
            queued=False,
            auto_transitions=False,
            send_event=True,
        )
        self.state: str
        self._outcome: tuple[str, str] | None = None  # (state, "ok" | "error")
        self._error: BaseException | None = None
        self._failed_in: str | None = None
        self._abort_reason = ""
        self._retry_refusal = ""
        self._resume_to = PHASES[0]
        self._settled = asyncio.Event()
        self._settled.set()
        self._entered: list[tuple[str, float]] = []
        self._t0: float | None = None
        self.fault: Fault | None = None
        self.attempts = 0
        self._taps: list[asyncio.Task[None]] = []
        self.part_min_width_mm = part_min_width_mm(scenario.part.thickness_mm, plan)
        #: The devices' health beside the run (``sdi_hw.executive.health``); None without
        #: monitors (doubles).
        self.health = (
            HealthWatcher(devices.health, self.run_view, self._health_fault)
            if devices.health
            else None
        )
        self._health_device: str | None = None

    # --- operator verbs -------------------------------------------------------------------

    async def run(self) -> RunSummary:
        """Run from the current state until done, aborted or fault; Ctrl-C (a cancellation
        of the caller) aborts safely and is then re-raised."""
        inner = asyncio.create_task(self._loop(), name="executive-runner")
        try:
            return await asyncio.shield(inner)
        except asyncio.CancelledError:
            await self.request_abort("cancelled (Ctrl-C)")
            await asyncio.gather(inner, return_exceptions=True)
            raise

    async def request_abort(self, reason: str = "operator") -> bool:
        """Abort whatever runs now; False when there is nothing to abort."""
        if self.state not in (*PHASES, "retry"):
            return False
        self._abort_reason = reason
        return bool(await self.abort())

    async def request_retry(self) -> RunSummary:
        """After an abort or a fault, once its handling (the arm's stop) has ended, as a new
        trigger cancels the one in progress: resume where it is safe, else from the start."""
        if self.state not in ("aborted", "fault"):
            raise ExecutiveError(f"cannot retry from {self.state}: only after an abort or a fault")
        await self._wait_settled()
        if not await self.retry():
            raise ExecutiveError(f"cannot retry from {self.state}: {self._retry_refusal}")
        return await self.run()

    def snapshot(self) -> dict[str, Any]:
        """For the live progress line: state, θ, ψ, wrist force, elapsed."""
        now = time.monotonic()
        theta, psi = self.proc.progress.angles(now)
        w = self.devices.ft.latest
        return {
            "state": self.state,
            "theta_deg": theta,
            "psi_deg": psi,
            "force_n": None if w is None else force_norm_n(w),
            "elapsed_s": 0.0 if self._t0 is None else now - self._t0,
        }

    async def close(self) -> None:
        """Stop the record taps (idempotent)."""
        for t in self._taps:
            t.cancel()
        await asyncio.gather(*self._taps, return_exceptions=True)
        self._taps.clear()

    # --- runner ---------------------------------------------------------------------------

    async def _loop(self) -> RunSummary:
        if not self._taps:
            self._taps = [
                asyncio.create_task(tap_wrench(self.raw_devices.ft, self.sink)),
                asyncio.create_task(tap_pose(self.raw_devices.arm, self.sink)),
            ]
            if self.health is not None:
                self._taps.append(asyncio.create_task(self.health.run(), name="health"))
        if self._t0 is None:
            self._t0 = time.monotonic()
            self._record_plan()
        self.attempts += 1
        if self.state == "idle":
            await self.start()
        while True:
            st = self.state
            if st in PHASES:
                if self._outcome == (st, "ok"):
                    await self.next()
                elif self._outcome == (st, "error"):
                    await self.fail()
                elif self._settled.is_set():
                    # The trigger came back with no outcome and nobody is stopping the arm:
                    # the cancellation was swallowed (outside cancel). Treat it as an abort.
                    self._abort_reason = "the runner was cancelled"
                    await self.abort()
                else:
                    await self._wait_settled()
            elif st == "retry":
                await self.resume()
            else:
                if st in ("aborted", "fault"):
                    await self._wait_settled()
                summary = self.summary()
                self.sink.write("/executive/summary", asdict(summary))
                return summary

    def slowdown(self) -> float:
        """How much longer than planned motions take now (the speed slider; ``slowed_by``)."""
        return slowed_by(self.raw_devices.arm)

    async def _wait_settled(self) -> None:
        try:
            async with asyncio.timeout(SETTLE_DEADLINE_S):
                await self._settled.wait()
        except TimeoutError:
            self.sink.write("/log", {"level": "error", "message": "abort handling overran"})

    # --- health (``sdi_hw.executive.health``) ---------------------------------------------

    def run_view(self) -> RunView | None:
        """What the health monitors may know now; None while no phase's work runs (between
        phases, aborted, fault, done)."""
        st = self.state
        if st not in PHASES or not self._settled.is_set():
            return None
        if self._outcome is not None and self._outcome[0] == st:
            return None  # the phase is over; the runner moves on
        proc, learned = self.proc, self.proc.learned
        holding = learned.holding
        still = holding and proc.grip_in_flight == 0 and proc.grip_commands == learned.hold_commands
        return RunView(
            state=st,
            holding=holding,
            grip_still=still,
            held_at=learned.held_at,
            part_min_width_mm=self.part_min_width_mm,
        )

    async def _health_fault(self, device: str, err: Exception) -> None:
        """A device's health failed while a phase runs: fault the run there, with ``err``."""
        if self.run_view() is None:
            return
        self._error = err
        self._health_device = device
        try:
            await self.fail()
        except Exception as exc:  # the fault path must not die in the watcher's task
            self._log_error(f"health fault handling failed: {exc!r}")

    # --- callbacks (called by the machine) ------------------------------------------------

    async def _run_phase(self, event: Any) -> None:
        phase = self.state
        self._outcome = None
        try:
            await getattr(self.proc, phase)()
        except Exception as exc:  # a failed step: the runner fires `fail`
            self._error = exc
            self._outcome = (phase, "error")
        else:
            self._outcome = (phase, "ok")

    def _note_timeout(self, event: Any) -> None:
        k = self.slowdown()
        slider = f" (the speed slider now at {100 / k:.0f} %)" if k > 1 else ""
        self._error = StepTimeout(
            f"state {self.state} exceeded its deadline of {event.state.timeout:.1f} s "
            f"at full speed{slider}"
        )

    def _begin_stop(self, event: Any) -> None:
        self._settled.clear()
        self._failed_in = event.state.name

    def _may_retry(self, event: Any) -> bool:
        fault = self.raw_devices.arm.safety_fault()
        self._retry_refusal = "" if fault is None else f"the arm reports {fault}; clear it first"
        return fault is None

    def _verified(self, event: Any) -> bool:
        v = self.proc.learned.verdict
        return v is not None and v.confirmed

    async def on_enter_aborted(self, event: Any) -> None:
        try:
            await self._stop_safely(self._failed_in or "?", retreat=True)
            self.sink.write(
                "/log",
                {
                    "level": "warning",
                    "message": f"aborted in {self._failed_in}: {self._abort_reason}",
                },
            )
        finally:
            self._settled.set()

    async def on_enter_fault(self, event: Any) -> None:
        try:
            err = self._error or ExecutiveError("unknown failure")
            state = self._failed_in or "?"
            self.fault = Fault(
                state=state, error=str(err), kind=type(err).__name__, readings=self._readings()
            )
            self.sink.write(
                "/log",
                {
                    "level": "error",
                    "message": self.fault.describe(),
                    "readings": self.fault.readings,
                },
            )
            await self._stop_safely(state, retreat=False)
        finally:
            self._settled.set()

    async def on_enter_retry(self, event: Any) -> None:
        failed = self._failed_in or PHASES[0]
        self._resume_to = RESUME_FROM.get(failed, PHASES[0])
        self._error = None
        self._health_device = None
        self.fault = None
        self._outcome = None
        self.sink.write(
            "/log", {"level": "info", "message": f"retry after {failed}: from {self._resume_to}"}
        )
        try:  # a stop over the secondary interface (RTDE lost) replaced the control program
            await self.devices.arm.restart_if_stopped()
        except Exception as exc:
            self._log_error(f"control program restart failed: {exc!r}")

    def _state_changed(self, event: Any) -> None:
        now = time.monotonic()
        self._entered.append((self.state, now))
        self.sink.write(
            "/executive/state",
            {
                "from": event.transition.source,
                "to": self.state,
                "trigger": event.event.name,
                "t_s": now,
            },
        )

    # --- abort and fault handling ---------------------------------------------------------

    async def _stop_safely(self, state: str, *, retreat: bool) -> None:
        """Stop the arm (own deadline), hold the gripper (never open), retreat if safe."""
        arm, grip = self.devices.arm, self.devices.gripper
        try:
            async with asyncio.timeout(STOP_DEADLINE_S):
                await arm.stop(decel_m_s2=self.stop_decel_m_s2())
        except Exception as exc:
            self._log_error(f"arm stop failed: {exc!r}")
        # The hold below is a gripper command: the 2F's object status no longer is the grasp's.
        self.proc.grip_commands += 1
        try:
            async with asyncio.timeout(HOLD_DEADLINE_S):
                await grip.stop()
        except Exception as exc:
            self._log_error(f"gripper hold failed: {exc!r}")
        if retreat and state in RETREAT_SAFE:
            try:
                if arm.safety_fault() is not None:
                    return
                async with asyncio.timeout(RETREAT_DEADLINE_S):
                    await self.proc.retreat_up()
            except Exception as exc:
                self._log_error(f"retreat failed: {exc!r}")

    def stop_decel_m_s2(self) -> float:
        """The deceleration of an abort's or a fault's stop (m/s²; the service sends its own
        stop at this one before the executive's)."""
        # Stop as firmly as the controller allows for tool motion (UR default max 2.5 m/s²,
        # and at least the scenario's own acceleration).
        return max(2.5, self.proc.accel_m_s2)

    def _log_error(self, msg: str) -> None:
        self.sink.write("/log", {"level": "error", "message": msg})

    def _readings(self) -> dict[str, Any]:
        """The last readings, each on its own: a dead link must not hide the fault itself."""
        snap = self.snapshot()
        w = self.raw_devices.ft.latest
        arm = self.raw_devices.arm
        out: dict[str, Any] = {"theta_deg": snap["theta_deg"], "psi_deg": snap["psi_deg"]}
        try:
            out["tcp_pose"] = [float(v) for v in arm.tcp_pose()]
        except Exception as exc:
            out["tcp_pose_error"] = repr(exc)
        try:
            out["arm_safety"] = arm.safety_fault()
        except Exception as exc:
            out["arm_safety_error"] = repr(exc)
        if w is not None:
            out["force_n"] = [float(v) for v in w.force]
            out["torque_nm"] = [float(v) for v in w.torque]
        if isinstance(self._error, ArmSafetyStop):
            out["cause"] = "arm"
        if self._health_device is not None:
            out["device"] = self._health_device
        trips = self.proc.trips
        if trips:
            out["guards"] = {k: round(v.value_n, 3) for k, v in trips.items()}
        return out

    def _record_plan(self) -> None:
        p, sc = self.plan, self.scenario
        self.sink.write(
            "/executive/plan",
            {
                "scenario": sc.name,
                "delta0_mm": float(p.delta0_mm),
                "theta0_deg": float(p.theta0_deg),
                "eps1_deg": float(p.eps1_deg),
                "eps2_deg": float(p.eps2_deg),
                "primitive": [w.primitive for w in p.path],
                "theta_deg": [float(w.theta_deg) for w in p.path],
                "psi_deg": [float(w.psi_deg) for w in p.path],
                "opening_mm": [float(w.opening_mm) for w in p.path],
            },
        )

    # --- summary --------------------------------------------------------------------------

    def summary(self) -> RunSummary:
        now = time.monotonic()
        phases: dict[str, float] = {}
        for (st, t), nxt in zip(self._entered, [*self._entered[1:], (None, now)], strict=True):
            if st in PHASES:
                phases[st] = phases.get(st, 0.0) + (nxt[1] - t)
        enter = {st: t for st, t in self._entered}
        released = self.proc.learned.released_at
        cycle = None
        ran_through = self.state in ("done", "unverified")
        if ran_through and released is not None and "contact_g" in enter:
            cycle = released - enter["contact_g"]
        verdict = self.proc.learned.verdict
        return RunSummary(
            success=self.state == "done",
            state=self.state,
            stopped_in=self._failed_in if self.state in ("aborted", "fault") else None,
            fault=None if self.fault is None else asdict(self.fault),
            elapsed_s=0.0 if self._t0 is None else now - self._t0,
            cycle_s=cycle,
            regrasp_s=phases.get("regrasp") if ran_through else None,
            phases_s=phases,
            attempts=self.attempts,
            verdict=None if verdict is None else verdict.to_dict(),
        )
