"""The arm's safety and program state, watched on every RTDE state.

``SafetyMonitor`` turns changes of ``safety_mode`` and ``runtime_state`` into ``SafetyEvent``s
(a queue and synchronous listeners) and keeps the protective- and emergency-stop flags the
executive polls. ``fault_in`` says why a state does not allow a command (the mailbox client
checks it on every state it waits on).
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import time
from collections.abc import Callable
from dataclasses import dataclass

from sdi_hw.drivers.ur import mailbox as mb
from sdi_hw.drivers.ur.errors import (
    ControllerFault,
    EmergencyStop,
    ProgramStopped,
    ProtectiveStop,
    URError,
)
from sdi_hw.drivers.ur.modes import (
    EMERGENCY_STOPS,
    MAY_MOVE,
    RuntimeState,
    SafetyMode,
    name_of,
)
from sdi_hw.drivers.ur.primary import ErrorCodeMessage, RobotMessage
from sdi_hw.drivers.ur.rtde.state import RTDEState

#: An ERROR_CODE message's report level from which it is an error of the controller's (the
#: primary interface's levels: 0 debug, 1 info, 2 warning, 3 violation, 4 fault; + 128 for
#: the DEVL_ ones).
WARNING_LEVEL = 2
#: How long a protective stop seen on RTDE waits for the controller's reason (s): the ERROR_CODE
#: comes on the secondary interface, sent in the same controller cycle but on another socket.
#: The arm is stopping by itself meanwhile.
REASON_WAIT_S = 0.05
#: An error report older than this (s) when the stop begins is an earlier one's, not its reason.
REASON_FRESH_S = 1.0


class SafetyEventKind(enum.Enum):
    PROTECTIVE_STOP = "protective_stop"
    EMERGENCY_STOP = "emergency_stop"
    NORMAL = "normal"
    PROGRAM_STOPPED = "program_stopped"
    SCRIPT_ERROR = "script_error"


@dataclass(frozen=True, slots=True)
class SafetyEvent:
    kind: SafetyEventKind
    t: float
    safety_mode: int
    detail: str = ""


def fault_in(s: RTDEState, session: int, stop_reason: str = "") -> URError | None:
    """Why ``s`` allows no command: a stop, a safety fault, or our program not running
    (``stop_reason``: what the controller said of its protective stop, if it said it)."""
    mode = s.integer("safety_mode")
    if mode == SafetyMode.PROTECTIVE_STOP:
        return ProtectiveStop(reason=stop_reason)
    if mode in EMERGENCY_STOPS:
        return EmergencyStop(f"the arm is emergency-stopped ({SafetyMode(mode).name})")
    if mode not in MAY_MOVE:
        return ControllerFault(f"safety mode {name_of(SafetyMode, mode, str(mode))}")
    runtime = s.integer("runtime_state")
    if runtime != RuntimeState.PLAYING or s[mb.SESSION] != session:
        name = name_of(RuntimeState, runtime, "?")
        return ProgramStopped(f"the control program is not running (runtime {name})")
    return None


class SafetyMonitor:
    """Safety-mode and program-state changes as events and flags (fed every RTDE state)."""

    def __init__(self) -> None:
        self.events: asyncio.Queue[SafetyEvent] = asyncio.Queue(maxsize=256)
        self.event_listeners: list[Callable[[SafetyEvent], None]] = []
        self.protective_stopped = asyncio.Event()
        self.emergency_stopped = asyncio.Event()
        #: When the last protective or emergency stop began (monotonic), for the unlock delay.
        self.last_stop_at: float | None = None
        #: The controller's last error report (``C153A0: Protective stop: force limit``) since
        #: the arm last ran normally: why it stopped, in the stop's error.
        self.stop_reason = ""
        self._reason_at = 0.0
        self._reason_seen = asyncio.Event()
        self._last_safety: int | None = None
        self._last_runtime: int | None = None

    def emit(self, kind: SafetyEventKind, mode: int, detail: str = "") -> None:
        ev = SafetyEvent(kind, time.monotonic(), mode, detail)
        with contextlib.suppress(asyncio.QueueFull):
            self.events.put_nowait(ev)
        for listener in self.event_listeners:
            listener(ev)

    def on_state(self, s: RTDEState) -> None:
        """An RTDE listener: events on every change of safety mode or runtime state."""
        mode = s.integer("safety_mode")
        runtime = s.integer("runtime_state")
        if mode != self._last_safety:
            if mode == SafetyMode.PROTECTIVE_STOP:
                self.last_stop_at = time.monotonic()
                if self.last_stop_at - self._reason_at > REASON_FRESH_S:
                    self._forget_reason()  # a report from before: not this stop's
                self.protective_stopped.set()
                self.emit(SafetyEventKind.PROTECTIVE_STOP, mode)
            elif mode in EMERGENCY_STOPS:
                self.last_stop_at = time.monotonic()
                self.emergency_stopped.set()
                self.emit(SafetyEventKind.EMERGENCY_STOP, mode)
            elif mode in MAY_MOVE and self._last_safety is not None:
                self._forget_reason()
                self.protective_stopped.clear()
                self.emergency_stopped.clear()
                self.emit(SafetyEventKind.NORMAL, mode)
            self._last_safety = mode
        if runtime != self._last_runtime:
            if self._last_runtime == RuntimeState.PLAYING and runtime == RuntimeState.STOPPED:
                self.emit(SafetyEventKind.PROGRAM_STOPPED, mode)
            self._last_runtime = runtime

    def fault(self, s: RTDEState, session: int) -> URError | None:
        """``fault_in`` with the controller's reason for a protective stop."""
        return fault_in(s, session, self.stop_reason)

    def on_robot_message(self, msg: RobotMessage) -> None:
        """A secondary-interface listener: keeps the controller's error reports (a protective
        stop comes with one: its code and what tripped it)."""
        p = msg.payload
        if isinstance(p, ErrorCodeMessage) and p.report_level & 0x7F >= WARNING_LEVEL:
            text = f": {p.text}" if p.text else ""
            self.stop_reason = f"C{p.code}A{p.argument}{text}"
            self._reason_at = time.monotonic()
            self._reason_seen.set()

    def _forget_reason(self) -> None:
        self.stop_reason = ""
        self._reason_seen.clear()

    async def explained(self, exc: URError) -> URError:
        """``exc``, or for a protective stop seen before the controller's reason came, the same
        stop with the reason (waited for up to ``REASON_WAIT_S``)."""
        if not isinstance(exc, ProtectiveStop) or exc.reason:
            return exc
        if not self.stop_reason:
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(REASON_WAIT_S):
                    await self._reason_seen.wait()
        return ProtectiveStop(reason=self.stop_reason) if self.stop_reason else exc

    def on_script_error(self, err: URError) -> None:
        """The control program reported an error (or was refused) on the secondary interface."""
        self.emit(SafetyEventKind.SCRIPT_ERROR, self._last_safety or 0, str(err))
