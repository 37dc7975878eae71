"""Helpers for the fake-UR tests: a tiny raw RTDE client, a primary-interface reader, and a
third-party client's script run in a child process.

Written from the wire spec, independent of both the fake's codec and the driver, so the tests
check the fake's bytes rather than the fake against itself.
"""

from __future__ import annotations

import asyncio
import json
import struct
import sys
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from sdi_hw.fakes.ur.controller import FakeURController

#: Generous wait for anything the fake does within a few cycles (the other core may be busy).
WAIT = 5.0
#: ur_rtde's calls block holding the GIL (an in-process fake would freeze), and its constructors
#: block forever when the controller never answers: it runs in a child with this timeout.
CHILD_TIMEOUT_S = 30.0


async def run_child(script: str, *args: str, timeout_s: float = CHILD_TIMEOUT_S) -> Any:
    """Run ``script`` in a child Python; it must exit 0 and print one JSON value."""
    proc = await asyncio.create_subprocess_exec(
        sys.executable,
        "-c",
        script,
        *args,
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.PIPE,
    )
    try:
        async with asyncio.timeout(timeout_s):
            out, err = await proc.communicate()
    except TimeoutError:
        proc.kill()
        await proc.wait()
        raise
    assert proc.returncode == 0, err.decode()
    return json.loads(out)


@asynccontextmanager
async def running(**kwargs) -> AsyncIterator[FakeURController]:
    ctrl = FakeURController(**kwargs)
    await ctrl.start()
    try:
        yield ctrl
    finally:
        await ctrl.stop()


class RawRTDE:
    """Send RTDE requests and read packages by hand."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.r, self.w = reader, writer

    @classmethod
    async def connect(cls, port: int) -> RawRTDE:
        r, w = await asyncio.open_connection("127.0.0.1", port)
        return cls(r, w)

    async def close(self) -> None:
        self.w.close()
        try:
            await self.w.wait_closed()
        except ConnectionError:
            pass

    def send(self, ptype: str, payload: bytes = b"") -> None:
        self.w.write(struct.pack(">HB", 3 + len(payload), ord(ptype)) + payload)

    async def read(self) -> tuple[str, bytes]:
        async with asyncio.timeout(WAIT):
            head = await self.r.readexactly(3)
            size, t = struct.unpack(">HB", head)
            body = await self.r.readexactly(size - 3)
        return chr(t), body

    async def request(self, ptype: str, payload: bytes = b"") -> bytes:
        self.send(ptype, payload)
        while True:
            t, body = await self.read()
            if t == ptype:
                return body

    async def handshake(self, names: list[str], freq: float = 500.0) -> list[str]:
        assert await self.request("V", struct.pack(">H", 2)) == b"\x01"
        body = await self.request("O", struct.pack(">d", freq) + ",".join(names).encode())
        return body[1:].decode().split(",")

    async def next_data(self) -> bytes:
        while True:
            t, body = await self.read()
            if t == "U":
                return body


async def read_primary(reader: asyncio.StreamReader) -> tuple[int, bytes]:
    """One primary-interface message: (message_type, body)."""
    async with asyncio.timeout(WAIT):
        head = await reader.readexactly(5)
        size, mtype = struct.unpack(">iB", head)
        body = await reader.readexactly(size - 5)
    return mtype, body


async def robot_messages(reader: asyncio.StreamReader, rmtype: int) -> tuple[bytes, bytes]:
    """Skip to the next ROBOT_MESSAGE of ``rmtype``; returns (10-byte header, payload)."""
    while True:
        mtype, body = await read_primary(reader)
        if mtype == 20 and body[9] == rmtype:
            return body[:10], body[10:]


async def send_script(port: int, text: str) -> None:
    _, w = await asyncio.open_connection("127.0.0.1", port)
    w.write(text.encode())
    await w.drain()
    w.close()
    await w.wait_closed()


def test_motion_events_outlive_a_flood_of_per_cycle_events() -> None:
    from sdi_hw.fakes.ur.eventlog import MAX_EVENTS, EventLog

    log = EventLog()
    log.add("decel_start", 0.0, cause="stopl")
    for k in range(MAX_EVENTS + 10):  # a long servo stream: one input package a cycle
        log.add("rtde_input", k * 0.002)
    log.add("at_rest", 1.0, cause="stopl")
    assert [e.kind for e in log.events if e.kind != "rtde_input"] == ["at_rest"]
    assert [e.kind for e in log.rare] == ["decel_start", "at_rest"]
