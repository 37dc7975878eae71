"""A hostile link between a driver and a fake: an in-process TCP or pty relay that splits,
coalesces, delays, drops, stalls and resets bytes under a seeded schedule.

The driver connects to the relay (a TCP port, or the slave path of the relay's own
pseudo-terminal); the relay connects to the fake (its TCP port, or the slave path of the
fake's pty) and pumps each direction through a :class:`Pipe` governed by a :class:`Hostility`:

- ``max_piece``: each burst is cut into pieces of 1..max_piece bytes (``1``: one-byte writes),
  every piece its own write, the event loop run between two writes so the receiver's read sees
  it alone;
- ``coalesce_s``: everything that arrives within this window of the first byte is forwarded
  together (several frames in one write);
- ``delay_s``: a random pause of up to this long before each piece;
- ``drop_prob``: each piece is lost with this probability (pty only: TCP does not lose bytes);

and, live, :meth:`Pipe.drop_next` (lose the next N bytes: one dropped byte or frame),
:meth:`Pipe.stall` / :meth:`Pipe.resume` (hold everything, then let the backlog through),
:meth:`Pipe.blackhole` (lose everything: sustained loss, a half-open TCP link), and
:meth:`TcpRelay.reset` (abort every connection with an RST; ``refuse`` keeps new ones out).

Test-only: drivers and fakes never import it. Every random choice comes from one
``random.Random(seed)`` per direction, so a failing schedule replays exactly.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import random
import socket
import tty
from collections.abc import Awaitable, Callable
from dataclasses import dataclass


@dataclass
class Hostility:
    """What one direction of the link does to the bytes it carries (see the module doc)."""

    max_piece: int = 0  # 0: forward bursts whole
    coalesce_s: float = 0.0
    delay_s: float = 0.0
    drop_prob: float = 0.0
    seed: int = 0


@dataclass
class PipeStats:
    """What one direction did, counted over every connection."""

    bytes_in: int = 0
    bytes_out: int = 0
    writes: int = 0
    dropped_bytes: int = 0
    drop_events: int = 0
    #: The most reads joined into one write by coalescing.
    most_reads_joined: int = 0
    one_byte_writes: int = 0


class Changes:
    """An event set on every change of a counter, so a test waits for a count, not a time."""

    def __init__(self) -> None:
        self._changed = asyncio.Event()

    def changed(self) -> None:
        self._changed.set()

    async def until(self, predicate: Callable[[], bool]) -> None:
        """Return once ``predicate()`` holds (checked at each change; bound it with a timeout)."""
        while not predicate():
            self._changed.clear()
            await self._changed.wait()


class Pipe:
    """One direction's schedule and state, shared by every connection of a relay."""

    def __init__(self, hostility: Hostility, name: str) -> None:
        self.name = name
        self.stats = PipeStats()
        self.changes = Changes()
        self._flowing = asyncio.Event()
        self._flowing.set()
        self._blackhole = False
        self._drop_next = 0
        self.set(hostility)

    def set(self, hostility: Hostility) -> None:
        """Change the schedule (reseeds the random source)."""
        self.hostility = hostility
        self.rng = random.Random(hostility.seed)

    def stall(self) -> None:
        """Hold every byte from now on (they flow again at :meth:`resume`)."""
        self._flowing.clear()

    def resume(self) -> None:
        """End a stall or a black hole."""
        self._blackhole = False
        self._flowing.set()

    def blackhole(self) -> None:
        """Lose every byte from now on, silently, until :meth:`resume`."""
        self._blackhole = True

    def drop_next(self, n_bytes: int) -> None:
        """Lose the next ``n_bytes`` bytes that would be written."""
        self._drop_next += n_bytes

    def _cut(self, data: bytes) -> list[bytes]:
        n = self.hostility.max_piece
        if n <= 0:
            return [data]
        pieces, pos = [], 0
        while pos < len(data):
            size = self.rng.randint(1, n)
            pieces.append(data[pos : pos + size])
            pos += size
        return pieces

    def _lose(self, piece: bytes) -> bytes:
        """What is left of ``piece`` after the drops it suffers."""
        if self._blackhole:
            self.stats.dropped_bytes += len(piece)
            return b""
        if self._drop_next:
            k = min(self._drop_next, len(piece))
            self._drop_next -= k
            self.stats.dropped_bytes += k
            self.stats.drop_events += 1
            return piece[k:]
        if self.hostility.drop_prob and self.rng.random() < self.hostility.drop_prob:
            self.stats.dropped_bytes += len(piece)
            self.stats.drop_events += 1
            return b""
        return piece

    async def pump(
        self,
        inbox: asyncio.Queue[bytes | None],
        write: Callable[[bytes], None],
        drain: Callable[[], Awaitable[None]],
    ) -> None:
        """Forward the chunks of ``inbox`` (None = end) through this schedule until the end."""
        while True:
            chunk = await inbox.get()
            if chunk is None:
                return
            self.stats.bytes_in += len(chunk)
            self.changes.changed()
            buf, reads = bytearray(chunk), 1
            if self.hostility.coalesce_s > 0:
                # one timer per window, then whatever came meanwhile (cheap: no task per read)
                await asyncio.sleep(self.hostility.coalesce_s)
                while not inbox.empty():
                    more = inbox.get_nowait()
                    if more is None:
                        inbox.put_nowait(None)  # the end, after this window's bytes
                        break
                    self.stats.bytes_in += len(more)
                    buf += more
                    reads += 1
            self.stats.most_reads_joined = max(self.stats.most_reads_joined, reads)
            for piece in self._cut(bytes(buf)):
                await self._flowing.wait()
                if self.hostility.delay_s > 0:
                    await asyncio.sleep(self.rng.uniform(0.0, self.hostility.delay_s))
                piece = self._lose(piece)
                if not piece:
                    continue
                write(piece)
                self.stats.writes += 1
                self.stats.bytes_out += len(piece)
                self.stats.one_byte_writes += len(piece) == 1
                await drain()
                if self.hostility.max_piece:
                    await asyncio.sleep(0)  # the receiver reads this piece on its own


async def _nothing() -> None:
    return None


class TcpRelay:
    """A TCP port that relays every connection to ``(host, port)`` through two pipes:
    ``up`` (driver → device) and ``down`` (device → driver)."""

    def __init__(
        self,
        host: str,
        port: int,
        *,
        up: Hostility | None = None,
        down: Hostility | None = None,
    ) -> None:
        self.target = (host, port)
        self.up = Pipe(up or Hostility(), "up")
        self.down = Pipe(down or Hostility(seed=1), "down")
        #: Refuse new connections (accept them and reset them at once).
        self.refuse = False
        self.accepted = 0
        self.changes = Changes()  # set on every accepted connection
        self.resets = 0
        self.port = 0
        self._server: asyncio.Server | None = None
        self._conns: set[tuple[asyncio.StreamWriter, asyncio.StreamWriter]] = set()
        self._tasks: set[asyncio.Task[None]] = set()
        self._stopping = False

    async def start(self) -> int:
        self._server = await asyncio.start_server(self._serve, "127.0.0.1", 0)
        self.port = self._server.sockets[0].getsockname()[1]
        return self.port

    async def stop(self) -> None:
        self._stopping = True
        if self._server is not None:
            self._server.close()
        await asyncio.sleep(0)  # a handler created at the last accept registers itself
        self.reset(count=False)
        for task in list(self._tasks):
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        if self._server is not None:
            await self._server.wait_closed()

    async def __aenter__(self) -> TcpRelay:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    @property
    def connections(self) -> int:
        return len(self._conns)

    def reset(self, *, count: bool = True) -> None:
        """Abort every open connection, both sides, with an RST (a pulled cable that the
        kernel notices, or a peer that crashed)."""
        for a, b in list(self._conns):
            for w in (a, b):
                _abort(w)
        self._conns.clear()
        self.resets += count

    async def _serve(self, dreader: asyncio.StreamReader, dwriter: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        self._tasks.add(task)
        try:
            self.accepted += 1
            self.changes.changed()
            if self.refuse or self._stopping:
                _abort(dwriter)
                return
            try:
                ureader, uwriter = await asyncio.open_connection(*self.target)
            except OSError:
                _abort(dwriter)
                return
            for w in (dwriter, uwriter):
                sock = w.get_extra_info("socket")
                if sock is not None:
                    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            pair = (dwriter, uwriter)
            self._conns.add(pair)
            await asyncio.gather(
                _tcp_direction(self.up, dreader, uwriter),
                _tcp_direction(self.down, ureader, dwriter),
                return_exceptions=True,
            )
            self._conns.discard(pair)
            for w in pair:
                _abort(w)
        except asyncio.CancelledError:
            pass  # stop(): asyncio.start_server's callback would log a cancelled handler
        finally:
            self._tasks.discard(task)


def _abort(w: asyncio.StreamWriter) -> None:
    transport = w.transport
    if not transport.is_closing():
        transport.abort()


async def _tcp_direction(
    pipe: Pipe, reader: asyncio.StreamReader, writer: asyncio.StreamWriter
) -> None:
    """Read from ``reader`` and pump through ``pipe`` into ``writer``; an end or an error on
    either side ends both (the other direction sees its socket aborted)."""
    inbox: asyncio.Queue[bytes | None] = asyncio.Queue()

    async def read() -> None:
        try:
            while data := await reader.read(65536):
                inbox.put_nowait(data)
        except (OSError, ConnectionError):
            pass
        inbox.put_nowait(None)

    reading = asyncio.create_task(read())
    try:
        await pipe.pump(inbox, writer.write, writer.drain)
    except (OSError, ConnectionError):
        pass
    finally:
        reading.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await reading
        _abort(writer)


class PtyRelay:
    """A pseudo-terminal of the relay's own (``path`` is its slave, for the driver) relayed to
    the fake's pty at ``target`` (its slave path) through ``up`` (driver → device) and
    ``down`` (device → driver)."""

    def __init__(
        self,
        target: str,
        *,
        up: Hostility | None = None,
        down: Hostility | None = None,
    ) -> None:
        self.target = target
        self.up = Pipe(up or Hostility(), "up")
        self.down = Pipe(down or Hostility(seed=1), "down")
        self.path = ""
        self._fds: list[int] = []
        self._tasks: list[asyncio.Task[None]] = []

    async def start(self) -> str:
        loop = asyncio.get_running_loop()
        master, slave = os.openpty()
        for fd in (master, slave):
            tty.setraw(fd)
        device = os.open(self.target, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(device)
        os.set_blocking(master, False)
        # The relay keeps its own slave open too, so the master sees no hang-up (EIO) while
        # the driver closes and reopens the port.
        self._fds = [master, slave, device]
        self.path = os.ttyname(slave)
        up_in: asyncio.Queue[bytes | None] = asyncio.Queue()
        down_in: asyncio.Queue[bytes | None] = asyncio.Queue()
        loop.add_reader(master, _pty_reader(master, up_in))
        loop.add_reader(device, _pty_reader(device, down_in))
        self._tasks = [
            asyncio.create_task(self.up.pump(up_in, _pty_writer(device), _nothing)),
            asyncio.create_task(self.down.pump(down_in, _pty_writer(master), _nothing)),
        ]
        return self.path

    async def stop(self) -> None:
        loop = asyncio.get_running_loop()
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        master, _, device = self._fds
        for fd in (master, device):
            loop.remove_reader(fd)
        for fd in self._fds:
            with contextlib.suppress(OSError):
                os.close(fd)
        self._fds = []

    async def __aenter__(self) -> PtyRelay:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()


def _pty_reader(fd: int, inbox: asyncio.Queue[bytes | None]) -> Callable[[], None]:
    def readable() -> None:
        try:
            data = os.read(fd, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # EIO: the other end went away (unplugged): stop reading it
            asyncio.get_running_loop().remove_reader(fd)
            inbox.put_nowait(None)
            return
        if data:
            inbox.put_nowait(data)

    return readable


def _pty_writer(fd: int) -> Callable[[bytes], None]:
    def write(data: bytes) -> None:
        view = memoryview(data)
        while view:
            try:
                n = os.write(fd, view)
            except BlockingIOError:
                return  # a full line loses the rest, as a serial line with nobody reading
            view = view[n:]

    return write
