"""A client of the control socket: find it, connect, ask, watch, wait for a run's end.

Light on imports on purpose (``sdi abort`` is typed when something goes wrong: it should
reach the service within Python's start-up, not after NumPy's).
"""

from __future__ import annotations

import asyncio
import os
from collections.abc import AsyncIterator, Callable, Mapping
from pathlib import Path
from typing import Any

import msgspec

from sdi_hw.service import protocol as p
from sdi_hw.service.errors import ErrorReply, NoService, ReplyTimeout, ServiceLost
from sdi_hw.service.paths import find_socket
from sdi_hw.service.status import RunInfo, Status

CONNECT_TIMEOUT_S = 5.0
#: How long each request may take to be answered (s): ``recover`` restarts the arm's control
#: program; ``start`` plans and checks the run before it is accepted.
REPLY_TIMEOUT_S: dict[str, float] = {
    "status": 5.0,
    "watch": 5.0,
    "abort": 10.0,
    "start": 120.0,
    "retry": 120.0,
    "recover": 180.0,
}


def _no_service(path: Path, exc: OSError) -> NoService:
    if isinstance(exc, PermissionError):
        return NoService(
            f"cannot open the control socket {path}: permission denied. Only its owner and "
            f"its group may (`ls -l {path}` shows them): join that group "
            "(`sudo usermod -aG GROUP $USER`, then log in again), or run as the service's user"
        )
    if isinstance(exc, ConnectionRefusedError):
        return NoService(
            f"nothing listens at {path}: the socket is left over from a service that stopped "
            "(`systemctl status sdi-hw`, or start `sdi service`)"
        )
    return NoService(f"cannot connect to the service at {path}: {exc.strerror or exc}")


class Client:
    """One connection to the service (``async with await Client.connect(...)``)."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter, path: Path):
        self.reader, self.writer, self.path = reader, writer, path
        self._next_id = 0

    @classmethod
    async def connect(
        cls, socket: str | os.PathLike[str] | None = None, env: Mapping[str, str] | None = None
    ) -> Client:
        """Connect to the first socket that exists (``paths.find_socket``)."""
        path = find_socket(socket, env)
        try:
            async with asyncio.timeout(CONNECT_TIMEOUT_S):
                reader, writer = await asyncio.open_unix_connection(
                    str(path), limit=p.MAX_REPLY_BYTES
                )
        except TimeoutError:
            raise NoService(
                f"the service at {path} did not accept within {CONNECT_TIMEOUT_S} s"
            ) from None
        except OSError as exc:
            raise _no_service(path, exc) from None
        return cls(reader, writer, path)

    async def close(self) -> None:
        self.writer.close()
        try:
            await self.writer.wait_closed()
        except (ConnectionError, OSError):
            pass

    async def __aenter__(self) -> Client:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    async def _line(self) -> p.Ok | p.Error | p.Update:
        try:
            line = await self.reader.readline()
        except ValueError:
            raise ServiceLost(
                f"the service sent a line longer than {p.MAX_REPLY_BYTES} bytes"
            ) from None
        except ConnectionError as exc:
            raise ServiceLost(f"the connection to the service broke: {exc}") from None
        if not line:
            raise ServiceLost(f"the service at {self.path} closed the connection (it stopped?)")
        return p.decode_reply(line)

    async def request(self, message: p.Request) -> Any:
        """Send one request; its reply's ``data``, or ``ErrorReply`` with the service's reason."""
        self._next_id += 1
        message.id = self._next_id
        op = str(type(message).__struct_config__.tag)
        try:
            self.writer.write(p.encode(message))
            await self.writer.drain()
        except ConnectionError as exc:
            raise ServiceLost(f"the connection to the service broke: {exc}") from None
        try:
            async with asyncio.timeout(REPLY_TIMEOUT_S.get(op, 30.0)):
                while True:
                    reply = await self._line()
                    if isinstance(reply, p.Update) or reply.id not in (message.id, None):
                        continue  # an update of an earlier watch, or an older reply
                    break
        except TimeoutError:
            raise ReplyTimeout(
                f"the service did not answer {op} within {REPLY_TIMEOUT_S[op]} s"
            ) from None
        if isinstance(reply, p.Error):
            raise ErrorReply(reply.code, reply.reason)
        return reply.data

    async def status(self) -> Status:
        return msgspec.convert(await self.request(p.StatusRequest()), Status)

    async def watch(self) -> AsyncIterator[Status]:
        """Every update from now on (the first is the status as it is)."""
        await self.request(p.Watch())
        while True:
            reply = await self._line()
            if isinstance(reply, p.Update):
                yield msgspec.convert(reply.data, Status)

    async def wait_for_end(
        self,
        run_id: str,
        attempt: int = 1,
        on_progress: Callable[[RunInfo], None] | None = None,
    ) -> RunInfo:
        """Watch until run ``run_id`` (at ``attempt`` or later) has ended; that run."""
        async for status in self.watch():
            run = status.find_run(run_id)
            if run is None:
                continue
            if on_progress is not None:
                on_progress(run)
            if run.ended and run.attempt >= attempt:
                return run
        raise ServiceLost("the update stream ended")  # pragma: no cover - watch never ends
