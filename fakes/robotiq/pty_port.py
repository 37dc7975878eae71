"""A pseudo-terminal a fake serves on: it holds the master, a client opens the slave path.

Unplug closes both ends (the client's reads fail as on a USB adapter pulled out). Replug opens
a fresh pty; if a ``link`` path was given, that symlink is re-pointed at the new slave, so a
client that opened the link path finds "the same port" again, as with a udev name on the cell.
The fake also keeps the slave fd open itself, so the master does not see a hang-up (EIO)
between two clients.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import tty
from collections.abc import Callable
from pathlib import Path

#: 8N1: one start bit, eight data bits, one stop bit.
BITS_PER_CHAR = 10


def wire_time_s(n_bytes: int, baudrate: int) -> float:
    """How long ``n_bytes`` take on a serial line at ``baudrate`` (8N1)."""
    return n_bytes * BITS_PER_CHAR / baudrate


#: The event loop's timers wake up to ~1 ms late (epoll rounds its timeout up to whole ms), so
#: a timed write is scheduled this much early and the rest is waited out on the clock.
TIMER_SLACK_S = 0.0012


def write_at(
    loop: asyncio.AbstractEventLoop, when: float, write: Callable[[], None]
) -> asyncio.TimerHandle:
    """Call ``write()`` at loop time ``when`` to within ~0.1 ms (a timer, then a short spin),
    so a fake's wire timing is the line's, not the event loop's timer granularity."""

    def fire() -> None:
        while loop.time() < when:
            pass
        write()

    return loop.call_at(max(when - TIMER_SLACK_S, loop.time()), fire)


class PtyPort:
    """One pseudo-terminal: data from the client goes to ``on_data``; ``write`` sends one chunk."""

    def __init__(self, on_data: Callable[[bytes], None], *, link: str | Path | None = None) -> None:
        self._on_data = on_data
        self._link = Path(link) if link is not None else None
        self._master: int | None = None
        self._slave: int | None = None
        self._slave_name = ""
        self._loop: asyncio.AbstractEventLoop | None = None
        self.dropped_bytes = 0

    @property
    def path(self) -> str:
        """The path a client opens (the link if there is one, else the slave's /dev/pts/N)."""
        return str(self._link) if self._link is not None else self._slave_name

    @property
    def slave_name(self) -> str:
        return self._slave_name

    @property
    def is_open(self) -> bool:
        return self._master is not None

    def open(self) -> str:
        """Create the pty (inside a running loop) and start reading; returns the client path."""
        self._loop = asyncio.get_running_loop()
        master, slave = os.openpty()
        tty.setraw(master)
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self._slave_name = os.ttyname(slave)
        if self._link is not None:
            tmp = self._link.with_name(self._link.name + ".new")
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
            tmp.symlink_to(self._slave_name)
            tmp.replace(self._link)
        self._loop.add_reader(master, self._readable)
        return self.path

    def _readable(self) -> None:
        assert self._master is not None
        try:
            data = os.read(self._master, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # EIO: no slave open any more; we keep one open, so rare
            return
        if data:
            self._on_data(data)

    def write(self, data: bytes) -> bool:
        """Send ``data`` in one write(); bytes the pty cannot take now are dropped (as a line
        with nobody reading loses them). Returns False when anything was dropped."""
        if self._master is None:
            self.dropped_bytes += len(data)
            return False
        try:
            n = os.write(self._master, data)
        except BlockingIOError:
            n = 0
        except OSError:
            n = 0
        if n < len(data):
            self.dropped_bytes += len(data) - n
            return False
        return True

    def unplug(self) -> None:
        """Close the pty: the client's next read fails, the path stops working."""
        if self._master is None:
            return
        if self._loop is not None:
            self._loop.remove_reader(self._master)
        for fd in (self._master, self._slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = None
        if self._link is not None:
            with contextlib.suppress(FileNotFoundError):
                self._link.unlink()

    def replug(self) -> str:
        """A new pty (and the link re-pointed at it); returns the client path."""
        self.unplug()
        return self.open()

    close = unplug
