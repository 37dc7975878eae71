"""Tiny scripted servers for the UR driver's tests (no test functions here).

Written with raw ``struct`` from the spec, not with the driver's codec, so a codec bug cannot
cancel itself out between client and server.
"""

from __future__ import annotations

import asyncio
import contextlib
import struct
from dataclasses import dataclass, field

TYPES = {
    "timestamp": "DOUBLE",
    "actual_q": "VECTOR6D",
    "actual_TCP_pose": "VECTOR6D",
    "robot_mode": "INT32",
    "safety_mode": "INT32",
    "runtime_state": "UINT32",
    "input_int_register_24": "INT32",
    "input_int_register_25": "INT32",
    "input_double_register_24": "DOUBLE",
}
FMT = {"DOUBLE": "d", "VECTOR6D": "6d", "INT32": "i", "UINT32": "I"}


def pkg(ptype: str, payload: bytes = b"") -> bytes:
    return struct.pack(">HB", 3 + len(payload), ord(ptype)) + payload


@dataclass
class RTDEScript:
    """How the scripted controller behaves."""

    version: tuple[int, int, int, int] = (5, 11, 1, 108318)
    accept_v2: bool = True
    in_use: set[str] = field(default_factory=set)
    #: Connections that still see IN_USE before it clears (a just-closed owner).
    in_use_for_connections: int = 10**9
    start_accepted: bool = True
    period_s: float = 0.002
    #: Controller cycles between packages (1 = every cycle); a list plays once per connection.
    skip_pattern: list[int] = field(default_factory=lambda: [1])
    stream: bool = True
    #: Send a text message before the V reply (clients must skip it).
    text_before_v: bool = False


class ScriptedRTDE:
    """An RTDE responder on loopback that records what each connection sent."""

    def __init__(self, script: RTDEScript | None = None) -> None:
        self.script = script or RTDEScript()
        self.port = 0
        self.connections = 0
        self.received: list[list[tuple[str, bytes]]] = []
        self.writers: list[asyncio.StreamWriter] = []
        self.connected = asyncio.Event()
        self.inputs_seen = asyncio.Event()
        self._server: asyncio.Server | None = None
        self._tasks: set[asyncio.Task[None]] = set()

    async def __aenter__(self) -> ScriptedRTDE:
        self._server = await asyncio.start_server(self._handle, "127.0.0.1", 0)
        self.port = self._server.sockets[0].getsockname()[1]
        return self

    async def __aexit__(self, *exc: object) -> None:
        assert self._server is not None
        self._server.close()
        for w in self.writers:
            w.close()
        for t in list(self._tasks):
            t.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        with contextlib.suppress(Exception):
            await self._server.wait_closed()

    def drop_all(self) -> None:
        for w in self.writers:
            w.transport.abort()

    def send_raw(self, data: bytes) -> None:
        self.writers[-1].write(data)

    async def _handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        self._tasks.add(task)
        self.connections += 1
        conn = self.connections
        log: list[tuple[str, bytes]] = []
        self.received.append(log)
        self.writers.append(writer)
        s = self.script
        out_names: list[str] = []
        in_recipes = 0
        proto = 2
        streamer: asyncio.Task[None] | None = None
        try:
            while True:
                head = await reader.readexactly(3)
                size, ptype = struct.unpack(">HB", head)
                payload = await reader.readexactly(size - 3)
                t = chr(ptype)
                log.append((t, payload))
                if t == "V":
                    if s.text_before_v:
                        writer.write(pkg("M", b"\x05hello\x03sim\x03"))
                    (ver,) = struct.unpack(">H", payload)
                    ok = s.accept_v2 or ver == 1
                    if ok:
                        proto = ver
                    writer.write(pkg("V", bytes([1 if ok else 0])))
                elif t == "v":
                    writer.write(pkg("v", struct.pack(">IIII", *s.version)))
                elif t == "O":
                    names = (payload[8:] if proto == 2 else payload).decode().split(",")
                    out_names = [n for n in names if n]
                    types = [TYPES.get(n, "NOT_FOUND") for n in out_names]
                    rid = 0 if "NOT_FOUND" in types else 1
                    head = bytes([rid]) if proto == 2 else b""
                    writer.write(pkg("O", head + ",".join(types).encode()))
                elif t == "I":
                    names = [n for n in payload.decode().split(",") if n]
                    types = []
                    for n in names:
                        if n in s.in_use and conn <= s.in_use_for_connections:
                            types.append("IN_USE")
                        else:
                            types.append(TYPES.get(n, "NOT_FOUND"))
                    bad = any(x in ("IN_USE", "NOT_FOUND") for x in types)
                    in_recipes += 0 if bad else 1
                    rid = 0 if bad else in_recipes
                    writer.write(pkg("I", bytes([rid]) + ",".join(types).encode()))
                elif t == "S":
                    writer.write(pkg("S", bytes([1 if s.start_accepted else 0])))
                    self.connected.set()
                    if s.stream and streamer is None:
                        streamer = asyncio.create_task(self._stream(writer, out_names, proto))
                elif t == "P":
                    if streamer is not None:
                        streamer.cancel()
                        streamer = None
                    writer.write(pkg("P", b"\x01"))
                elif t == "U":
                    self.inputs_seen.set()
                await writer.drain()
        except (asyncio.IncompleteReadError, ConnectionError):
            pass
        finally:
            if streamer is not None:
                streamer.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await streamer
            writer.close()
            self._tasks.discard(task)

    async def _stream(self, writer: asyncio.StreamWriter, names: list[str], proto: int) -> None:
        s = self.script
        fmt = ">" + "".join(FMT[TYPES[n]] for n in names)
        cycle = 0
        k = 0
        while True:
            values: list[float | int] = []
            for n in names:
                typ = TYPES[n]
                if n == "timestamp":
                    values.append(cycle * s.period_s)
                elif typ == "VECTOR6D":
                    values.extend([0.1, 0.2, 0.3, 0.0, 3.14, 0.0])
                elif n == "safety_mode":
                    values.append(1)
                elif n == "runtime_state":
                    values.append(2)
                else:
                    values.append(7)
            rid = b"\x01" if proto == 2 else b""
            writer.write(pkg("U", rid + struct.pack(fmt, *values)))
            step = s.skip_pattern[k % len(s.skip_pattern)]
            k += 1
            cycle += step
            await asyncio.sleep(s.period_s)


class LineServer:
    """A loopback server that greets, then answers each line from a dict (or a default)."""

    def __init__(self, greeting: bytes, replies: dict[str, str], default: str = "?") -> None:
        self.greeting, self.replies, self.default = greeting, replies, default
        self.lines: list[str] = []
        self.port = 0
        self._server: asyncio.Server | None = None
        self._writers: list[asyncio.StreamWriter] = []

    async def __aenter__(self) -> LineServer:
        self._server = await asyncio.start_server(self._handle, "127.0.0.1", 0)
        self.port = self._server.sockets[0].getsockname()[1]
        return self

    async def __aexit__(self, *exc: object) -> None:
        assert self._server is not None
        self._server.close()
        for w in self._writers:
            w.close()
        with contextlib.suppress(Exception):
            await self._server.wait_closed()

    async def _handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self._writers.append(writer)
        writer.write(self.greeting)
        try:
            while line := await reader.readline():
                text = line.decode().rstrip("\n")
                self.lines.append(text)
                reply = self.replies.get(text.lower(), self.default)
                writer.write(reply.encode() + b"\n")
                await writer.drain()
        except ConnectionError:
            pass
        finally:
            writer.close()
