"""The program runner: the running URScript program, its secondaries and its RTDE watchdogs.

Scripts arrive from 30001–30003 (:meth:`ProgramRunner.submit_script`), are compiled against
the built-ins and replace the running program (a ``sec`` program runs alongside). Each cycle
the controller calls :meth:`ProgramRunner.step`. The runner owns ``runtime_state``; around
it, it needs only what :class:`~sdi_hw.fakes.ur.ports.ProgramHost` declares.
"""

from __future__ import annotations

import time

from sdi_hw.fakes.ur import primary_codec as pc
from sdi_hw.fakes.ur.modes import RuntimeState
from sdi_hw.fakes.ur.motion import Idle, Stop
from sdi_hw.fakes.ur.ports import ProgramHost
from sdi_hw.fakes.ur.safety import PROGRAM_STOP_DECEL_RAD_S2, SCRIPT_REFUSED_CODE
from sdi_hw.fakes.ur.urscript.errors import CompileError, ScriptRuntimeError
from sdi_hw.fakes.ur.urscript.interpreter import Builtin, Halt, Interpreter
from sdi_hw.fakes.ur.urscript.parser import compile_program
from sdi_hw.fakes.ur.variables import INPUTS

# Bound once: an Enum member looked up on its class costs ~0.2 µs on 3.11 (checked per cycle).
_PLAYING = RuntimeState.PLAYING


class ProgramRunner:
    """Runs the program (and ``sec`` programs) on a controller; answers play/pause/stop."""

    def __init__(
        self, host: ProgramHost, builtins: dict[str, Builtin], input_updated: dict[str, float]
    ) -> None:
        self.host = host
        self.builtins = builtins
        self.known = frozenset(builtins)
        #: When each RTDE input was last written (the register bank's), for the watchdogs.
        self.input_updated = input_updated
        self.interp: Interpreter | None = None
        self.program_name = ""
        self.runtime_state = RuntimeState.STOPPED
        self.secondaries: list[Interpreter] = []
        #: input name → (min frequency, action, time armed)
        self.watchdogs: dict[str, tuple[float, str, float]] = {}

    # --- each cycle ---------------------------------------------------------------------

    def step(self) -> None:
        """One control cycle: the watchdogs, then the program, then the secondary programs."""
        if self.watchdogs and self.runtime_state == _PLAYING:
            self._check_watchdogs()
        interp = self.interp
        if interp is not None and self.runtime_state == _PLAYING:
            self._step_program(interp, primary=True)
        if self.secondaries:
            for sec in list(self.secondaries):
                self._step_program(sec, primary=False)

    def _step_program(self, interp: Interpreter, primary: bool) -> None:
        try:
            interp.step()
        except ScriptRuntimeError as exc:
            self._report_runtime(exc, interp.program.name)
            if primary:
                self.end()
            else:
                self.secondaries.remove(interp)
            return
        except Halt:
            pass
        if interp.finished:
            if primary:
                self.end()
            elif interp in self.secondaries:
                self.secondaries.remove(interp)

    def _check_watchdogs(self) -> None:
        h = self.host
        now = time.monotonic()
        for name, (freq, action, armed) in list(self.watchdogs.items()):
            last = max(self.input_updated.get(name, 0.0), armed)
            if action != "ignore" and now - last > 1.0 / freq:
                h.log.add("watchdog", h.timestamp, variable=name, action=action)
                h.textmsg(f"RTDE watchdog: {name} not updated at {freq:g} Hz")
                if action == "stop":
                    h.begin_stop(PROGRAM_STOP_DECEL_RAD_S2, False, "watchdog")
                    self.end(decel=False)
                else:
                    h.begin_stop(PROGRAM_STOP_DECEL_RAD_S2, False, "watchdog_pause")
                    self.runtime_state = RuntimeState.PAUSED
                return

    def set_watchdog(self, name: str, freq: float, action: str) -> None:
        """``rtde_set_watchdog``: pause or stop the program if ``name`` goes stale."""
        if name not in INPUTS:
            raise ScriptRuntimeError(f"rtde_set_watchdog: unknown input {name!r}")
        if freq <= 0:
            raise ScriptRuntimeError("rtde_set_watchdog: min_frequency must be > 0")
        self.watchdogs[name] = (freq, action, time.monotonic())

    # --- scripts ------------------------------------------------------------------------

    def submit_script(self, text: str, port: str) -> None:
        """A script arrived on 30001–30003: compile it and run it (replacing the program)."""
        h = self.host
        h.log.add("script_received", h.timestamp, port=port, size=len(text))
        ts = h.ts_us()
        if h.refuses_scripts():
            h.log.add("script_rejected", h.timestamp, port=port)
            h.broadcast(
                pc.error_code(
                    ts,
                    SCRIPT_REFUSED_CODE,
                    0,
                    pc.VIOLATION_LEVEL,
                    "Script refused: not in Remote Control",
                )
            )
            return
        try:
            program = compile_program(text, self.known)
        except CompileError as exc:
            h.log.add("compile_error", h.timestamp, text=exc.text, line=exc.line, column=exc.column)
            h.broadcast(pc.runtime_exception(ts, exc.line, exc.column, exc.text))
            return
        interp = Interpreter(program, self.builtins)
        if program.secondary:
            self.secondaries.append(interp)
            return
        if self.interp is not None:
            self.end(decel=True)
        if not h.safety.can_run_program():
            text_ = "Program cannot start: robot is not running or not in normal safety mode"
            h.broadcast(pc.runtime_exception(ts, 0, 0, text_))
            h.log.add("runtime_exception", h.timestamp, text=text_, line=0, column=0)
            return
        self.interp = interp
        self.program_name = program.name
        self.runtime_state = RuntimeState.PLAYING
        self.watchdogs.clear()
        h.log.add("program_started", h.timestamp, name=program.name)
        h.broadcast(pc.key_message(ts, 0, 0, "PROGRAM_XXX_STARTED", program.name))

    def _report_runtime(self, exc: ScriptRuntimeError, name: str) -> None:
        h = self.host
        h.log.add(
            "runtime_exception",
            h.timestamp,
            text=exc.text,
            line=exc.line,
            column=exc.column,
            program=name,
        )
        h.broadcast(pc.runtime_exception(h.ts_us(), exc.line, exc.column, exc.text))

    def end(self, decel: bool = True) -> None:
        """Stop the program (if one runs); ``decel``: bring a moving arm to rest."""
        interp = self.interp
        if interp is None:
            return
        h = self.host
        interp.kill()
        self.interp = None
        self.runtime_state = RuntimeState.STOPPED
        self.watchdogs.clear()
        if decel and not isinstance(h.motion, Idle | Stop):
            h.begin_stop(PROGRAM_STOP_DECEL_RAD_S2, False, "program_stopped")
        h.log.add("program_stopped", h.timestamp, name=interp.program.name)
        h.broadcast(pc.key_message(h.ts_us(), 0, 0, "PROGRAM_XXX_STOPPED", interp.program.name))

    # --- play / pause / stop --------------------------------------------------------------

    def play(self) -> bool:
        if self.interp is None or not self.host.safety.can_run_program():
            return False
        self.runtime_state = RuntimeState.PLAYING
        return True

    def pause(self) -> bool:
        if self.runtime_state != _PLAYING:
            return False
        self.runtime_state = RuntimeState.PAUSED
        self.host.begin_stop(PROGRAM_STOP_DECEL_RAD_S2, False, "paused")
        return True

    def stop_program(self, why: str) -> bool:
        self.end()
        return True

    def pause_on_stop(self) -> None:
        """A protective stop pauses a playing program (resumable with ``play``)."""
        if self.runtime_state == _PLAYING:
            self.runtime_state = RuntimeState.PAUSED
