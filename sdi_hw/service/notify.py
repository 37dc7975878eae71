"""systemd's notify protocol (sd_notify(3)) in a few lines: one datagram of ``KEY=value`` lines.

systemd passes ``$NOTIFY_SOCKET`` (a path, or ``@name`` in the abstract namespace) to a
``Type=notify`` service and, with ``WatchdogSec=``, ``$WATCHDOG_USEC`` (and ``$WATCHDOG_PID``:
the process meant to ping). Without ``$NOTIFY_SOCKET`` every call is a no-op returning False,
so the same code runs by hand. A failed send is logged once and never raised: telling systemd
is never a reason to stop the cell.
"""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import MutableMapping

log = logging.getLogger(__name__)

#: The variables systemd sets for a notify service (removed from the environment with
#: ``unset=True`` so that child processes, e.g. the simulated cell, do not inherit them).
NOTIFY_VARS = ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID")


def _address(value: str) -> str:
    """``@name`` is the abstract socket ``\\0name``; anything else is a path."""
    return "\0" + value[1:] if value.startswith("@") else value


def _watchdog_interval_s(usec: str | None, pid: str | None) -> float | None:
    """Half of ``$WATCHDOG_USEC`` (s) if the watchdog is on and meant for this process."""
    if not usec:
        return None
    if pid:
        try:
            if int(pid) != os.getpid():
                return None
        except ValueError:
            return None
    try:
        value = int(usec)
    except ValueError:
        return None
    return value / 2e6 if value > 0 else None


class Notifier:
    """Messages to systemd: ``ready``, ``status``, ``watchdog``, ``stopping``."""

    def __init__(self, address: str | None, watchdog_interval_s: float | None = None) -> None:
        self.address = address or None
        #: How often to send ``WATCHDOG=1`` (half of ``WatchdogSec``), or None: no watchdog.
        self.watchdog_interval_s = watchdog_interval_s if self.address else None
        self._sock: socket.socket | None = None
        self._warned = False

    @classmethod
    def from_env(
        cls, env: MutableMapping[str, str] | None = None, *, unset: bool = False
    ) -> Notifier:
        """From systemd's variables; ``unset`` removes them from ``env`` afterwards."""
        env = os.environ if env is None else env
        notifier = cls(
            env.get("NOTIFY_SOCKET"),
            _watchdog_interval_s(env.get("WATCHDOG_USEC"), env.get("WATCHDOG_PID")),
        )
        if unset:
            for name in NOTIFY_VARS:
                env.pop(name, None)
        return notifier

    @property
    def enabled(self) -> bool:
        return self.address is not None

    def send(self, *lines: str) -> bool:
        """One datagram of ``lines``; False when not under systemd or the send failed."""
        if self.address is None:
            return False
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            self._sock.sendto("\n".join(lines).encode(), _address(self.address))
        except OSError as exc:
            if not self._warned:
                log.warning("cannot notify systemd at %s: %s", self.address, exc)
                self._warned = True
            return False
        return True

    def ready(self, status: str | None = None) -> bool:
        return self.send("READY=1", *([f"STATUS={status}"] if status else []))

    def status(self, text: str) -> bool:
        """The one-line text ``systemctl status`` shows (newlines would end it early)."""
        return self.send("STATUS=" + " ".join(text.split()))

    def watchdog(self) -> bool:
        return self.send("WATCHDOG=1")

    def stopping(self, status: str | None = None) -> bool:
        return self.send("STOPPING=1", *([f"STATUS={status}"] if status else []))

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
