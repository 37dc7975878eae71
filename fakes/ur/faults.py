"""Fault hooks for tests: misbehave on purpose, at the protocol level."""

from __future__ import annotations

import time

from sdi_hw.fakes.ur.ports import FaultTarget

INTERFACES = ("rtde", "primary", "secondary", "realtime", "dashboard")


class Faults:
    """The hooks of one controller (``ctrl.faults``)."""

    def __init__(self, ctrl: FaultTarget) -> None:
        self.ctrl = ctrl
        #: Scripts still to refuse (``reject_next_script``).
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
            self.ctrl.server_for(name).stalled_until = time.monotonic() + seconds
        self.ctrl.log.add("fault", self.ctrl.timestamp, hook="stall", interface=interface)

    def corrupt_next(self, interface: str = "rtde") -> None:
        """The next package sent on ``interface`` has a size field below the header size."""
        for name in self._targets(interface):
            self.ctrl.server_for(name).corrupt = True
        self.ctrl.log.add("fault", self.ctrl.timestamp, hook="corrupt", interface=interface)

    def half_open(self) -> None:
        """The RTDE peer vanishes without a FIN (a pulled cable): the connections open now go
        silent and unread, and are never closed; new connections work."""
        vanish = getattr(self.ctrl.server_for("rtde"), "vanish", None)
        if vanish is None:
            raise ValueError("this controller's RTDE server cannot go half-open")
        vanish()
        self.ctrl.log.add("fault", self.ctrl.timestamp, hook="half_open", interface="rtde")

    def speed_slider(self, fraction: float = 0.5) -> None:
        """The pendant's speed slider moved to ``fraction`` (0..1): every motion but stops and
        speed commands slows by it, and RTDE's ``speed_scaling`` says so."""
        if not 0.0 <= fraction <= 1.0:
            raise ValueError(f"speed slider fraction {fraction!r}: 0..1")
        self.ctrl.speed_fraction = float(fraction)
        self.ctrl.log.add("fault", self.ctrl.timestamp, hook="speed_slider", fraction=fraction)

    def remote_control(self, on: bool = False) -> None:
        """The pendant switched to Local (``on`` False) or back to Remote control: in Local the
        controller refuses scripts and the dashboard's remote-only commands."""
        self.ctrl.remote_control = bool(on)
        self.ctrl.log.add("fault", self.ctrl.timestamp, hook="remote_control", on=on)

    def protective_stop(self) -> None:
        self.ctrl.safety.protective_stop("injected")

    def estop(self) -> None:
        self.ctrl.safety.estop()

    def release_estop(self) -> None:
        self.ctrl.safety.release_estop()

    def reject_next_script(self) -> None:
        """Refuse the next script with ERROR_CODE C210 (as in Local control mode)."""
        self.reject_scripts += 1

    def take_script_rejection(self) -> bool:
        """Whether to refuse the script that just arrived (uses up one ``reject_next_script``)."""
        if not self.reject_scripts:
            return False
        self.reject_scripts -= 1
        return True
