"""Primary/secondary framing and robot messages (typed, errors as ``ScriptError``), script
upload, and the dashboard client (replies parsed, refusals raised with the controller's text)."""

from __future__ import annotations

import asyncio
import struct

import pytest
from test_ur_support import LineServer

from sdi_hw.drivers.ur import primary
from sdi_hw.drivers.ur.dashboard import GREETING_PREFIX, DashboardClient
from sdi_hw.drivers.ur.errors import (
    ControllerRefused,
    IllegalRequest,
    LinkLost,
    ProtocolError,
    ScriptError,
)

WAIT = 5.0


def robot_message(kind: int, body: bytes, source: int = -2) -> bytes:
    inner = struct.pack(">QbB", 123456, source, kind) + body
    return struct.pack(">iB", 5 + len(inner), 20) + inner


def version_message() -> bytes:
    name = b"URControl"
    body = struct.pack(">b", len(name)) + name + struct.pack(">BBii", 5, 11, 1, 108318)
    return robot_message(3, body + b"06-12-2021, 10:00:00")


def runtime_exception(line: int, col: int, text: bytes) -> bytes:
    return robot_message(10, struct.pack(">II", line, col) + text)


def key_message(title: bytes, text: bytes) -> bytes:
    return robot_message(7, struct.pack(">iiB", 0, 0, len(title)) + title + text)


def error_code(code: int, level: int, text: bytes) -> bytes:
    # layout as URCL parses it: data_type is one byte (the spec's table says four)
    return robot_message(6, struct.pack(">iiiBI", code, 0, level, 0, 0) + text)


def robot_state(mode: int, protective: bool) -> bytes:
    sub = struct.pack(">IBQ7?bB", 5 + 8 + 7 + 2, 0, 99, True, True, True, False, protective,
                      True, False, mode, 0)  # fmt: skip
    other = struct.pack(">IB", 9, 1) + b"\x00" * 4  # an unknown-to-us sub-package, skipped
    body = other + sub
    return struct.pack(">iB", 5 + len(body), 16) + body


def test_decode_robot_messages() -> None:
    f = primary.MessageFramer()
    stream = version_message() + runtime_exception(3, 5, b"syntax_error_on_line:3:end:")
    stream += key_message(b"PROGRAM_XXX_STARTED", b"sdi_control")
    stream += error_code(153, 2, b"C153A1")
    stream += robot_state(7, True)
    msgs = []
    for i in range(0, len(stream), 7):  # fed in awkward chunks
        for mtype, body in f.feed(stream[i : i + 7]):
            msgs.extend(primary.decode_messages(mtype, body))
    assert isinstance(msgs[0].payload, primary.VersionMessage)
    assert (msgs[0].payload.name, msgs[0].payload.major, msgs[0].payload.build) == (
        "URControl",
        5,
        108318,
    )
    exc = msgs[1].payload
    assert isinstance(exc, primary.RuntimeExceptionMessage)
    err = exc.error()
    assert isinstance(err, ScriptError) and (err.line, err.column) == (3, 5)
    assert "syntax_error_on_line:3:end:" in str(err)
    assert msgs[2].payload == primary.KeyMessage(0, 0, "PROGRAM_XXX_STARTED", "sdi_control")
    assert msgs[3].payload.code == 153 and msgs[3].payload.text == "C153A1"
    assert isinstance(msgs[4], primary.RobotModeData)
    assert msgs[4].robot_mode == 7 and msgs[4].protective_stopped


@pytest.mark.parametrize(
    "data",
    [
        struct.pack(">iB", 2, 20),  # size smaller than the header
        struct.pack(">iB", 1 << 24, 20),  # absurd size
    ],
)
def test_malformed_primary_framing(data: bytes) -> None:
    with pytest.raises(ProtocolError):
        primary.MessageFramer().feed(data)


def test_truncated_robot_message() -> None:
    with pytest.raises(ProtocolError):
        primary.decode_robot_message(struct.pack(">QbB", 1, 0, 10) + b"\x00\x00")
    with pytest.raises(ProtocolError):
        primary.decode_robot_message(b"\x00" * 4)
    with pytest.raises(ProtocolError):
        primary.decode_robot_state(struct.pack(">IB", 50, 0))


async def _primary_server(greeting: bytes, received: list[bytes], then: bytes = b""):
    async def handle(r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
        w.write(greeting)
        data = await r.readuntil(b"end\n")
        received.append(data)
        w.write(then)
        await w.drain()
        await r.read()
        w.close()

    return await asyncio.start_server(handle, "127.0.0.1", 0)


async def test_primary_client_version_upload_and_errors() -> None:
    received: list[bytes] = []
    then = runtime_exception(2, 3, b"compile_error_name_not_found:nope:")
    server = await _primary_server(version_message(), received, then)
    port = server.sockets[0].getsockname()[1]
    c = primary.PrimaryClient("127.0.0.1", port)
    try:
        ver = await c.connect()
        assert (ver.major, ver.minor) == (5, 11)
        errors: list[primary.RobotMessage] = []
        got = asyncio.Event()

        def on(msg: primary.RobotMessage) -> None:
            if isinstance(msg.payload, primary.RuntimeExceptionMessage):
                errors.append(msg)
                got.set()

        c.listeners.append(on)
        c.send_script("def x():\n  nope()\nend")  # newline appended
        async with asyncio.timeout(WAIT):
            await got.wait()
        assert received == [b"def x():\n  nope()\nend\n"]
        assert errors[0].payload.error().text == "compile_error_name_not_found:nope:"
    finally:
        await c.close()
        server.close()
    with pytest.raises(LinkLost):
        c.send_script("def y():\nend\n")


async def test_primary_client_without_version_message() -> None:
    server = await asyncio.start_server(lambda r, w: w.close(), "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    try:
        with pytest.raises(LinkLost, match="VERSION"):
            await primary.PrimaryClient("127.0.0.1", port).connect()
    finally:
        server.close()


DASH_REPLIES = {
    "power on": "Powering on",
    "power off": "Powering off",
    "brake release": "Brake releasing",
    "unlock protective stop": "Cannot unlock protective stop until 5s after occurrence. "
    "Always inspect cause of protective stop before unlocking",
    "close safety popup": "closing safety popup",
    "robotmode": "Robotmode: RUNNING",
    "safetystatus": "Safetystatus: PROTECTIVE_STOP",
    "programstate": "PLAYING sdi_control",
    "running": "Program running: true",
    "play": "Failed to execute: play",
    "stop": "Stopped",
    "is in remote control": "true",
}


async def test_dashboard_commands_and_refusals() -> None:
    greeting = (GREETING_PREFIX + "\n").encode()
    async with LineServer(greeting, DASH_REPLIES, "could not understand") as srv:
        async with DashboardClient("127.0.0.1", srv.port) as d:
            await d.power_on()
            await d.brake_release()
            await d.close_safety_popup()
            await d.stop()
            assert await d.robot_mode() == "RUNNING"
            assert await d.safety_status() == "PROTECTIVE_STOP"
            assert await d.program_state() == ("PLAYING", "sdi_control")
            assert await d.running() is True
            assert await d.is_in_remote_control() is True
            with pytest.raises(ControllerRefused, match="Cannot unlock protective stop until 5s"):
                await d.unlock_protective_stop()
            with pytest.raises(ControllerRefused, match="Failed to execute: play"):
                await d.play()
            with pytest.raises(IllegalRequest):
                await d.command("popup hi\nshutdown")
            with pytest.raises(IllegalRequest):
                await d.popup("x\rshutdown")
            with pytest.raises(IllegalRequest):
                await d.command("stop\n")  # a trailing newline would desync the replies
        assert "shutdown" not in srv.lines
        assert srv.lines[0] == "power on"


async def test_dashboard_bad_greeting() -> None:
    async with LineServer(b"Hello\n", {}) as srv:
        with pytest.raises(ProtocolError, match="greeting"):
            await DashboardClient("127.0.0.1", srv.port).connect()


async def test_dashboard_closed_mid_command() -> None:
    async def handle(r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
        w.write((GREETING_PREFIX + "\n").encode())
        await r.readline()
        w.close()

    server = await asyncio.start_server(handle, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    try:
        async with DashboardClient("127.0.0.1", port) as d:
            with pytest.raises(LinkLost):
                await d.robot_mode()
    finally:
        server.close()
