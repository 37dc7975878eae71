"""SIGTERM and SIGINT during ``sdi run``: abort safely, end the run, exit with the abort code.

The first signal writes the arm's stop at once (no await before it), then has the executive
abort (the gripper holds, the record gets its summary) and ends the run as it stands: no
retry is offered, the record is closed and ``sdi run`` exits 128 + the signal (130 for
SIGINT, 143 for SIGTERM; ``exit_code``). Before the executive exists (planning, starting the
simulated cell, connecting) nothing moves: the signal cancels that instead. A second signal
exits at once, after the stop has been sent (the simulated cell's child goes with its parent).
In a terminal's raw mode Ctrl-C is a key, not a signal: it aborts as the ``a`` key does.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
from typing import Any

from sdi_hw.drivers.ur.arm import Arm
from sdi_hw.executive.machine import Executive
from sdi_hw.executive.session import ExecutiveHook
from sdi_hw.executive.states import TERMINAL
from sdi_hw.output import progress

SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: Between two abort requests while the executive is between states (s).
ABORT_POLL_S = 0.05


class RunSignals:
    """The signal handlers of one ``sdi run`` (``install`` inside its event loop)."""

    def __init__(self) -> None:
        #: The first signal received, if any.
        self.signal: int | None = None
        #: Set on the first signal: the console ends the run as it stands.
        self.stop = asyncio.Event()
        #: The arm driver once connected (its stop is written in the handler itself).
        self.arm: Arm | None = None
        self.ex: Executive | None = None
        self._main: asyncio.Task[Any] | None = None
        self._abort: asyncio.Task[None] | None = None

    @property
    def exit_code(self) -> int | None:
        return None if self.signal is None else 128 + self.signal

    def install(self) -> None:
        loop = asyncio.get_running_loop()
        self._main = asyncio.current_task()
        for sig in SIGNALS:
            loop.add_signal_handler(sig, self._on_signal, sig)

    def remove(self) -> None:
        loop = asyncio.get_running_loop()
        for sig in SIGNALS:
            loop.remove_signal_handler(sig)

    def hook(self, then: ExecutiveHook | None = None) -> ExecutiveHook:
        """An ``on_executive`` hook that notes the executive, then runs ``then`` (if any)."""

        async def note(ex: Executive) -> None:
            self.ex = ex
            if then is not None:
                await then(ex)

        return note

    def _on_signal(self, sig: int) -> None:
        name = signal.Signals(sig).name
        if self.signal is not None:
            progress(f"sdi run: second {name}: exiting at once (the stop was sent)")
            os._exit(128 + sig)
        self.signal = sig
        if self.arm is not None and self.ex is not None:
            with contextlib.suppress(Exception):  # the link is down: the watchdog stops it
                self.arm.stop_now(self.ex.stop_decel_m_s2())
        self.stop.set()
        if self.ex is None:
            progress(f"sdi run: {name}: stopping (nothing moves yet)")
            if self._main is not None:
                self._main.cancel()
            return
        progress(f"sdi run: {name}: aborting the run (arm stopped, gripper held) ...")
        self._abort = asyncio.get_running_loop().create_task(self._abort_run(self.ex, name))

    async def _abort_run(self, ex: Executive, name: str) -> None:
        while ex.state not in TERMINAL:
            if await ex.request_abort(f"signal {name}"):
                return
            await asyncio.sleep(ABORT_POLL_S)  # between two states: ask again
