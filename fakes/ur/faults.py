"""Fault hooks for tests: misbehave on purpose, at the protocol level."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from sdi_hw.fakes.ur.controller import FakeURController

INTERFACES = ("rtde", "primary", "secondary", "realtime", "dashboard")


class Faults:
    def __init__(self, ctrl: FakeURController) -> None:
        self.ctrl = ctrl
        self.reject_scripts = 0

    def _targets(self, interface: str) -> list[str]:
        if interface == "all":
            return list(INTERFACES)
        if interface not in INTERFACES:
            raise ValueError(f"unknown interface {interface!r}; one of {INTERFACES} or 'all'")
        return [interface]

    def drop(self, interface: str = "rtde") -> None:
        """Close every connection on ``interface`` (the server keeps listening)."""
        for name in self._targets(interface):
            self.ctrl.server_for(name).drop()
        self.ctrl.log.add("fault", self.ctrl.timestamp, hook="drop", interface=interface)

    def stall(self, interface: str = "rtde", seconds: float = 1.0) -> None:
        """Send nothing on ``interface`` for ``seconds`` (connections stay open)."""
        for name in self._targets(interface):
            srv = self.ctrl.server_for(name)
            if hasattr(srv, "stalled_until"):
                srv.stalled_until = time.monotonic() + seconds
        self.ctrl.log.add("fault", self.ctrl.timestamp, hook="stall", interface=interface)

    def corrupt_next(self, interface: str = "rtde") -> None:
        """The next package sent on ``interface`` has a size field below the header size."""
        for name in self._targets(interface):
            srv = self.ctrl.server_for(name)
            if hasattr(srv, "corrupt"):
                srv.corrupt = True
        self.ctrl.log.add("fault", self.ctrl.timestamp, hook="corrupt", interface=interface)

    def protective_stop(self) -> None:
        self.ctrl.protective_stop("injected")

    def estop(self) -> None:
        self.ctrl.estop()

    def release_estop(self) -> None:
        self.ctrl.release_estop()

    def reject_next_script(self) -> None:
        """Refuse the next script with ERROR_CODE C210 (as in Local control mode)."""
        self.reject_scripts += 1
