"""The control socket: an asyncio Unix stream server speaking ``protocol`` to a ``CellRunner``.

Several clients at once, each on its own task. Commands are logged with the caller's uid
(``SO_PEERCRED``). ``start``, ``retry`` and ``recover`` take turns (one at a time, so two
starts cannot both pass the runner's "a run is going" check); ``abort`` and ``status`` never
wait behind them, and an abort's stop goes out before its log line. Watchers get every update
of the runner's feed written straight into their transport, never awaited: a watcher whose
unsent data passes ``Limits.watcher_buffer_bytes`` skips updates, and one that stays behind
for ``Limits.watcher_stall_s`` is dropped, so a slow reader can never hold back the loop that
runs the cell.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import logging
import os
import socket
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sdi_hw import __version__
from sdi_hw.errors import ConfigError, SdiError
from sdi_hw.logs import event
from sdi_hw.service import protocol as p
from sdi_hw.service.errors import ProtocolError, Refused
from sdi_hw.service.runner import CellRunner
from sdi_hw.service.socket_file import bind_control_socket, remove_socket
from sdi_hw.service.status import CellStatus, ServiceInfo, Status

log = logging.getLogger(__name__)

#: Operations that change the cell and take turns (abort is not among them: it never waits).
_TURN_TAKING = frozenset({"start", "retry", "recover"})
#: The operation that stops the arm: nothing before its stop, not even its log line.
_STOPS = "abort"
#: Queries, logged at debug level (``sdi status --watch`` in a loop would flood the journal).
_QUERIES = frozenset({"status"})


@dataclass(frozen=True)
class Limits:
    """Bounds of the control socket."""

    max_line_bytes: int = p.MAX_LINE_BYTES
    #: A watcher with more unsent bytes than this skips updates until it catches up.
    watcher_buffer_bytes: int = 256 * 1024
    #: A watcher that skips updates for this long is dropped (s).
    watcher_stall_s: float = 10.0
    #: A client that does not take its reply within this time is dropped (s).
    reply_drain_s: float = 10.0
    #: Connections beyond this are told the service is busy and closed.
    max_clients: int = 64


@dataclass(frozen=True)
class Peer:
    """The process at the other end of a connection (``SO_PEERCRED``)."""

    pid: int
    uid: int
    gid: int


def peer_of(writer: asyncio.StreamWriter) -> Peer | None:
    sock = writer.get_extra_info("socket")
    if sock is None:
        return None
    try:
        raw = sock.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
    except OSError:
        return None
    return Peer(*struct.unpack("3i", raw))


class _Client:
    """One connection: its peer, whether it watches, how far behind it is."""

    def __init__(self, writer: asyncio.StreamWriter, peer: Peer | None, limits: Limits) -> None:
        self.writer = writer
        self.peer = peer
        self.limits = limits
        self.watching = False
        self.lagging_since: float | None = None
        self.skipped = 0

    @property
    def who(self) -> dict[str, Any]:
        return {
            "uid": None if self.peer is None else self.peer.uid,
            "pid": None if self.peer is None else self.peer.pid,
        }

    async def reply(self, message: p.Reply) -> None:
        self.writer.write(p.encode(message))
        try:
            async with asyncio.timeout(self.limits.reply_drain_s):
                await self.writer.drain()
        except TimeoutError:
            event(log, "client dropped", level=logging.WARNING, why="not reading", **self.who)
            self.writer.transport.abort()

    def offer(self, line: bytes, now: float) -> str:
        """Write an update unless this watcher is too far behind: ``sent``, ``skipped`` or
        ``dropped``; never waits."""
        transport = self.writer.transport
        if transport.is_closing():
            return "skipped"
        if transport.get_write_buffer_size() > self.limits.watcher_buffer_bytes:
            self.skipped += 1
            if self.lagging_since is None:
                self.lagging_since = now
            elif now - self.lagging_since >= self.limits.watcher_stall_s:
                event(
                    log,
                    "watcher dropped",
                    level=logging.WARNING,
                    why=f"behind for {now - self.lagging_since:.1f} s",
                    skipped=self.skipped,
                    **self.who,
                )
                transport.abort()
                return "dropped"
            return "skipped"
        self.lagging_since = None
        transport.write(line)
        return "sent"


class ControlServer:
    """The control socket at ``path`` (mode ``mode``, group ``group``) over ``runner`` (which
    ``attach`` replaces: the service serves a ``StartingRunner`` while it tries the devices)."""

    def __init__(
        self,
        runner: CellRunner,
        path: str | os.PathLike[str],
        *,
        group: str | int | None = None,
        mode: int = 0o660,
        limits: Limits | None = None,
        records_dir: str | os.PathLike[str] = "",
    ) -> None:
        self.runner = runner
        self.path = Path(path)
        self.group = group
        self.mode = mode
        self.limits = limits or Limits()
        self.records_dir = str(records_dir)
        #: ``starting``, ``ready`` or ``stopping`` (set by the process around the server).
        self.state = "starting"
        self.skipped_updates = 0
        self.dropped_watchers = 0
        self._t0 = time.monotonic()
        self._server: asyncio.Server | None = None
        self._inode: int | None = None
        self._clients: dict[asyncio.Task[Any], _Client] = {}
        self._pump_task: asyncio.Task[None] | None = None
        self._turn = asyncio.Lock()
        self._listeners: list[Callable[[CellStatus], None]] = []

    # --- life -----------------------------------------------------------------------------

    async def start(self) -> None:
        """Bind and listen (``SocketInUse`` if another service answers there), and start
        forwarding the runner's updates."""
        sock, self._inode = bind_control_socket(self.path, self.group, self.mode)
        self._server = await asyncio.start_unix_server(
            self._serve_client, sock=sock, limit=self.limits.max_line_bytes
        )
        self._pump_task = asyncio.create_task(self._pump(), name="service-updates")

    async def attach(self, runner: CellRunner) -> None:
        """Serve ``runner`` from now on; watchers get its status at once."""
        if self._pump_task is not None:
            self._pump_task.cancel()
            await asyncio.gather(self._pump_task, return_exceptions=True)
        self.runner = runner
        self._broadcast(runner.status())
        self._pump_task = asyncio.create_task(self._pump(), name="service-updates")

    async def close(self) -> None:
        """Stop listening, close every connection, remove the socket (idempotent)."""
        if self._server is not None:
            self._server.close()
            self._server = None
        if self._pump_task is not None:
            self._pump_task.cancel()
            await asyncio.gather(self._pump_task, return_exceptions=True)
            self._pump_task = None
        tasks = list(self._clients)
        for task, client in self._clients.items():
            client.writer.transport.abort()
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        self.remove_socket()

    def remove_socket(self) -> None:
        """Remove the socket file now, if it is still this server's (idempotent, no await:
        also for an exit at once)."""
        remove_socket(self.path, self._inode)
        self._inode = None

    def on_update(self, callback: Callable[[CellStatus], None]) -> None:
        """Call ``callback`` with each update of the runner's feed (e.g. systemd ``STATUS=``)."""
        self._listeners.append(callback)

    # --- what the service reports ---------------------------------------------------------

    def service_info(self) -> ServiceInfo:
        return ServiceInfo(
            state=self.state,
            pid=os.getpid(),
            version=__version__,
            protocol=p.PROTOCOL_VERSION,
            socket=str(self.path),
            records_dir=self.records_dir,
            uptime_s=round(time.monotonic() - self._t0, 3),
            clients=len(self._clients),
            watchers=sum(c.watching for c in self._clients.values()),
            skipped_updates=self.skipped_updates,
            dropped_watchers=self.dropped_watchers,
            tasks=_task_count(),
            threads=threading.active_count(),
        )

    def status(self, cell: CellStatus | None = None) -> Status:
        return Status(service=self.service_info(), cell=cell or self.runner.status())

    # --- connections ----------------------------------------------------------------------

    async def _serve_client(
        self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter
    ) -> None:
        task = asyncio.current_task()
        assert task is not None
        client = _Client(writer, peer_of(writer), self.limits)
        if len(self._clients) >= self.limits.max_clients:
            await client.reply(
                p.Error(
                    code=p.BUSY,
                    reason=f"the service has {len(self._clients)} clients already; try again",
                )
            )
            writer.close()
            return
        self._clients[task] = client
        try:
            await self._converse(reader, client)
        except (ConnectionError, asyncio.IncompleteReadError):
            pass
        finally:
            self._clients.pop(task, None)
            writer.close()
            with contextlib.suppress(ConnectionError, OSError, asyncio.CancelledError):
                await writer.wait_closed()

    async def _converse(self, reader: asyncio.StreamReader, client: _Client) -> None:
        while True:
            try:
                line = await reader.readline()
            except ValueError:  # longer than the limit: no way to find the next line
                await client.reply(
                    p.Error(
                        code=p.TOO_LONG,
                        reason=f"a request line is at most {self.limits.max_line_bytes} bytes; "
                        "the connection is closed",
                    )
                )
                return
            if not line:
                return
            if not line.strip():
                continue
            try:
                req = p.decode_request(line)
            except ProtocolError as exc:
                event(log, "bad request", level=logging.WARNING, code=exc.code, **client.who)
                await client.reply(p.Error(code=exc.code, reason=exc.reason, op=exc.op, id=exc.rid))
                continue
            await client.reply(await self._carry_out(req, client))
            if isinstance(req, p.Watch):
                client.watching = True
                client.offer(p.encode(p.Update(data=self.status())), time.monotonic())

    async def _carry_out(self, req: p.AnyRequest, client: _Client) -> p.Reply:
        op = str(type(req).__struct_config__.tag)
        level = logging.DEBUG if op in _QUERIES else logging.INFO
        if op == _STOPS:
            # The stop first: the runner writes it before its first await, and this line is
            # written at the loop's next turn, right after (a log write may block on a busy
            # journal; the stop must not wait behind it).
            asyncio.get_running_loop().call_soon(
                functools.partial(event, log, "command", level=level, op=op, **client.who)
            )
        else:
            event(log, "command", level=level, op=op, **client.who)
        try:
            if op in _TURN_TAKING and self.state == "stopping":
                raise Refused(f"{op} refused: the service is stopping")
            if op in _TURN_TAKING:
                async with self._turn:
                    data = await self._dispatch(req)
            else:
                data = await self._dispatch(req)
        except (Refused, ConfigError) as exc:
            reason = str(exc) if str(exc).startswith(f"{op} refused") else f"{op} refused: {exc}"
            event(log, "refused", level=logging.WARNING, op=op, reason=reason, **client.who)
            return p.Error(code=p.REFUSED, reason=reason, op=op, id=req.id)
        except SdiError as exc:
            event(log, "failed", level=logging.ERROR, op=op, reason=str(exc), **client.who)
            return p.Error(code=p.FAILED, reason=f"{op} failed: {exc}", op=op, id=req.id)
        except Exception as exc:
            log.exception("%s failed inside the service", op)
            return p.Error(
                code=p.INTERNAL,
                reason=f"{op} failed inside the service: {type(exc).__name__}: {exc} "
                "(its log has the traceback)",
                op=op,
                id=req.id,
            )
        return p.Ok(op=op, data=data, id=req.id)

    async def _dispatch(self, req: p.AnyRequest) -> Any:
        r = self.runner
        if isinstance(req, p.StatusRequest):
            return self.status()
        if isinstance(req, p.Start):
            run_id = await r.start(req)
            return {"run_id": run_id, "run": r.status().run}
        if isinstance(req, p.Retry):
            run_id = await r.retry()
            return {"run_id": run_id, "run": r.status().run}
        if isinstance(req, p.Abort):
            await r.abort(req.reason)
            return self.status()
        if isinstance(req, p.Recover):
            await r.recover()
            return self.status()
        if isinstance(req, p.Watch):
            return {"watching": True}
        raise AssertionError(f"no handler for {req!r}")  # pragma: no cover - OPS is closed

    # --- updates --------------------------------------------------------------------------

    async def _pump(self) -> None:
        try:
            async for cell in self.runner.updates():
                for callback in self._listeners:
                    try:
                        callback(cell)
                    except Exception:
                        log.exception("an update listener failed")
                self._broadcast(cell)
        except Exception:
            log.exception("the runner's update feed failed: watchers get no more updates")

    def _broadcast(self, cell: CellStatus) -> None:
        watchers = [c for c in self._clients.values() if c.watching]
        if not watchers:
            return
        line = p.encode(p.Update(data=self.status(cell)))
        now = time.monotonic()
        for client in watchers:
            outcome = client.offer(line, now)
            if outcome == "skipped":
                self.skipped_updates += 1
            elif outcome == "dropped":
                self.dropped_watchers += 1
                client.watching = False


def _task_count() -> int:
    """The running loop's unfinished tasks (0 outside a loop)."""
    try:
        return len(asyncio.all_tasks())
    except RuntimeError:
        return 0
