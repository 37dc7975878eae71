"""The spec's example frames, byte for byte, on both sides of the 2F link.

Driver and fake could both lean on pymodbus, so here neither side's bytes come from it:
the fake gets the spec's request frames written raw on its pty, and the driver talks to a
hand-written responder that plays the spec's reply frames back from a pty master.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import time
import tty

import pytest

from sdi_hw.config.robotiq import GripperLinkConfig
from sdi_hw.drivers.robotiq.gripper import Gripper
from sdi_hw.drivers.robotiq.gripper_codec import ObjectStatus, encode_command
from sdi_hw.fakes.robotiq.gripper_fake import FakeGripper

WAIT_S = 3.0
#: A silent device: no reply within this long counts as silence (replies come in < 10 ms).
SILENCE_S = 0.15

RESET = "09 10 03 E8 00 03 06 00 00 00 00 00 00 73 30"
ACTIVATE = "09 10 03 E8 00 03 06 01 00 00 00 00 00 72 E1"
WRITE_ACK = "09 10 03 E8 00 03 01 30"
CLOSE = "09 10 03 E8 00 03 06 09 00 00 FF FF FF 42 29"
OPEN = "09 10 03 E8 00 03 06 09 00 00 00 FF FF 72 19"
STATUS1_FC03 = "09 03 07 D0 00 01 85 CF"
STATUS1_FC04 = "09 04 07 D0 00 01 30 0F"
STATUS3_FC04 = "09 04 07 D0 00 03 B1 CE"


def h(text: str) -> bytes:
    return bytes.fromhex(text)


class RawLine:
    """The client end of a pty, opened raw: write bytes, read what comes back."""

    def __init__(self, path: str) -> None:
        self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(self.fd)
        self._buf = bytearray()
        self._event = asyncio.Event()
        asyncio.get_running_loop().add_reader(self.fd, self._readable)

    def _readable(self) -> None:
        with contextlib.suppress(BlockingIOError):
            self._buf += os.read(self.fd, 1024)
            self._event.set()

    def write(self, data: bytes) -> None:
        os.write(self.fd, data)

    async def read(self, n: int, within_s: float = WAIT_S) -> bytes:
        async with asyncio.timeout(within_s):
            while len(self._buf) < n:
                self._event.clear()
                await self._event.wait()
        out = bytes(self._buf[:n])
        del self._buf[:n]
        return out

    async def exchange(self, request: str, reply_len: int) -> bytes:
        self.write(h(request))
        return await self.read(reply_len)

    async def silent(self, request: bytes) -> bool:
        self.write(request)
        try:
            await self.read(1, SILENCE_S)
        except TimeoutError:
            return True
        return False

    def close(self) -> None:
        asyncio.get_running_loop().remove_reader(self.fd)
        os.close(self.fd)


@pytest.fixture
async def line():
    async with FakeGripper(activation_s=0.3) as fake:
        raw = RawLine(fake.port)
        raw.fake = fake
        yield raw
        raw.close()


async def test_fake_answers_the_spec_activation_sequence(line):
    assert await line.exchange(RESET, 8) == h(WRITE_ACK)
    assert await line.exchange(ACTIVATE, 8) == h(WRITE_ACK)
    assert await line.exchange(STATUS1_FC03, 7) == h("09 03 02 11 00 55 D5")  # activating
    assert await line.exchange(STATUS1_FC04, 7) == h("09 04 02 11 00 54 A1")
    deadline = time.monotonic() + WAIT_S
    while (reply := await line.exchange(STATUS1_FC03, 7)) != h("09 03 02 31 00 4C 15"):
        assert reply == h("09 03 02 11 00 55 D5") and time.monotonic() < deadline
        await asyncio.sleep(0.02)
    assert await line.exchange(STATUS1_FC04, 7) == h("09 04 02 31 00 4D 61")


async def test_fake_answers_spec_moves(line):
    await line.exchange(RESET, 8)
    await line.exchange(ACTIVATE, 8)
    await asyncio.sleep(0.35)  # the fake's activation time; the status below proves it ended
    assert await line.exchange(STATUS1_FC04, 7) == h("09 04 02 31 00 4D 61")
    assert await line.exchange(CLOSE, 8) == h(WRITE_ACK)
    moving = await line.exchange(STATUS3_FC04, 11)
    assert moving[:7] == h("09 04 06 39 00 00 FF")  # gOBJ=0 and gPR echoed before the motion
    deadline = time.monotonic() + WAIT_S
    while (await line.exchange(STATUS3_FC04, 11))[3] != 0xF9:
        assert time.monotonic() < deadline
        await asyncio.sleep(0.02)
    assert await line.exchange(OPEN, 8) == h(WRITE_ACK)
    deadline = time.monotonic() + WAIT_S
    while (reply := await line.exchange(STATUS3_FC04, 11)) != h("09 04 06 F9 00 00 00 03 00 13 CA"):
        assert time.monotonic() < deadline
        await asyncio.sleep(0.02)
    # FC23: write the close, one cycle, read the status: moving, gPR = FF.
    reply = await line.exchange("09 17 07 D0 00 03 03 E8 00 03 06 09 00 00 FF FF FF E6 3E", 11)
    assert reply[:7] == h("09 17 06 39 00 00 FF")
    # pyrobotiqgripper's one-register activate+go: the reply counts one register.
    assert await line.exchange("09 10 03 E8 00 01 02 09 00 E3 E8", 8) == h(
        "09 10 03 E8 00 01 80 F1"
    )


async def test_fake_is_silent_on_wrong_id_and_bad_crc_and_skips_noise(line):
    frame = h(STATUS1_FC04)
    wrong_id = bytes([0x05]) + frame[1:]
    assert await line.silent(wrong_id)
    bad_crc = frame[:-1] + bytes([frame[-1] ^ 0xFF])
    assert await line.silent(bad_crc)
    # Garbage in front of a good request: dropped byte by byte, then answered.
    line.write(b"\x00\x13" + frame)
    assert (await line.read(7))[:3] == h("09 04 02")
    assert line.fake.slave.crc_errors >= 1
    # A broadcast (id 0) is applied but never answered.
    body = bytes([0]) + h(ACTIVATE)[1:-2]
    assert await line.silent(body + h(crc(body.hex(" "))))
    assert line.fake.model.gSTA == 1  # applied: the activation started


async def test_fake_exceptions(line):
    bad_address = "09 04 0B B8 00 01"
    assert await line.exchange(bad_address + " " + crc(bad_address), 5) == h("09 84 02 43 03")
    # byte count that does not match the register count: exception 03
    bad = "09 10 03 E8 00 02 06 00 00 00 00 00 00"
    reply = await line.exchange(bad + " " + crc(bad), 5)
    assert reply[:3] == h("09 90 03")
    # an unknown function code: exception 01
    req = "09 2B 0E 01 00"
    reply = await line.exchange(req + " " + crc(req), 5)
    assert reply[:3] == h("09 AB 01")


def crc(text: str) -> str:
    from sdi_hw.fakes.robotiq.rtu_slave import crc16

    return crc16(h(text)).to_bytes(2, "little").hex(" ")


# --- the driver against golden replies from a hand-written responder ----------------------
class GoldenResponder:
    """Holds a pty master; answers each known request with the spec's reply bytes."""

    def __init__(self, script: dict[bytes, bytes]) -> None:
        self.script = script
        self.requests: list[bytes] = []
        master, slave = os.openpty()
        tty.setraw(master)
        tty.setraw(slave)
        os.set_blocking(master, False)
        self.master, self.slave = master, slave
        self.path = os.ttyname(slave)
        self._buf = bytearray()
        asyncio.get_running_loop().add_reader(master, self._readable)

    def _readable(self) -> None:
        with contextlib.suppress(BlockingIOError):
            self._buf += os.read(self.master, 1024)
        for request, reply in self.script.items():
            if self._buf.startswith(request):
                del self._buf[: len(request)]
                self.requests.append(request)
                os.write(self.master, reply)

    def close(self) -> None:
        asyncio.get_running_loop().remove_reader(self.master)
        os.close(self.master)
        os.close(self.slave)


async def test_driver_decodes_golden_replies_and_sends_golden_requests():
    states = iter([h("09 04 06 39 00 00 FF 0E 0A B6 6D"), h("09 04 06 B9 00 00 FF BD 00 5C 9A")])
    responder = GoldenResponder({h(CLOSE): h(WRITE_ACK), h(RESET): h(WRITE_ACK)})
    responder.script[h(STATUS3_FC04)] = next(states)
    try:
        cfg = GripperLinkConfig(port=responder.path, timeout_s=0.2, retries=0)
        async with Gripper(cfg) as g:
            await g.write_command(
                encode_command(act=True, gto=True, position=255, speed=255, force=255)
            )
            moving = await g.read_status()
            assert moving.gOBJ == ObjectStatus.MOVING and moving.gPR == 255 and moving.gPO == 14
            responder.script[h(STATUS3_FC04)] = next(states)
            grip = await g.read_status()
            assert grip.gOBJ == ObjectStatus.CONTACT_CLOSING and grip.gPO == 189
            await g.write_command(encode_command(act=False))
        assert responder.requests == [h(CLOSE), h(STATUS3_FC04), h(STATUS3_FC04), h(RESET)]
    finally:
        responder.close()
