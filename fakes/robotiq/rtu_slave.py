"""The device side of Modbus RTU, hand-written from the spec (§1.1, §2.11), not from pymodbus.

A pty has no inter-frame gaps, so requests are cut out of the byte stream by function code
and length. The dispatcher calls a register handler and builds the reply, or an exception,
or nothing (wrong id, bad CRC, broadcast).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass

from sdi_hw.fakes.robotiq.errors import ModbusException

#: Modbus exception codes.
ILLEGAL_FUNCTION, ILLEGAL_ADDRESS, ILLEGAL_VALUE = 1, 2, 3
#: A partial request older than this is thrown away (spec §2.11: "about 50 ms").
PARTIAL_FRAME_TIMEOUT_S = 0.05


def crc16(data: bytes | bytearray) -> int:
    """CRC-16/MODBUS (spec §1.2): start 0xFFFF, reflected polynomial 0xA001."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return crc


def _crc_ok(frame: bytes | bytearray) -> bool:
    return crc16(frame[:-2]) == struct.unpack_from("<H", frame, len(frame) - 2)[0]


def with_crc(body: bytes) -> bytes:
    return body + struct.pack("<H", crc16(body))


@dataclass
class Request:
    device_id: int
    function: int
    frame: bytes


def request_length(buf: bytes | bytearray) -> int | None:
    """Length of the request at the start of ``buf`` (None: need more bytes; 0: unknown FC)."""
    if len(buf) < 2:
        return None
    fc = buf[1]
    if fc in (0x01, 0x02, 0x03, 0x04, 0x05, 0x06):
        return 8
    if fc in (0x0F, 0x10):
        return None if len(buf) < 7 else 9 + buf[6]
    if fc == 0x17:
        return None if len(buf) < 11 else 13 + buf[10]
    return 0


class RegisterHandler:
    """What a device answers; override the ones it supports (default: illegal function)."""

    def read(self, function: int, address: int, count: int) -> list[int]:
        raise ModbusException(ILLEGAL_FUNCTION)

    def write(self, address: int, values: list[int]) -> None:
        raise ModbusException(ILLEGAL_FUNCTION)

    def cycle(self) -> None:
        """One control cycle between the write and the read of an FC23 exchange."""


class RtuSlave:
    """Cuts requests out of a byte stream and answers them for one device id."""

    def __init__(
        self,
        handler: RegisterHandler,
        device_id: int,
        send: Callable[[bytes, bytes], None],
        clock: Callable[[], float],
    ) -> None:
        self.handler = handler
        self.device_id = device_id
        self._send = send  # (request frame, reply frame)
        self._clock = clock
        self._buf = bytearray()
        self._last_rx = 0.0
        self.crc_errors = 0
        self.requests = 0
        self.skip_leading: int | None = None  # a byte value to skip before a request (FT: 0xFF)

    def feed(self, data: bytes) -> None:
        now = self._clock()
        if self._buf and now - self._last_rx > PARTIAL_FRAME_TIMEOUT_S:
            self._buf.clear()
        self._last_rx = now
        self._buf += data
        self._parse()

    def _parse(self) -> None:
        buf = self._buf
        while buf:
            if self.skip_leading is not None and buf[0] == self.skip_leading:
                del buf[0]
                continue
            n = request_length(buf)
            if n is None:
                return
            if n == 0:  # unknown function code: its length is whatever prefix the CRC closes
                n = next((k for k in range(4, len(buf) + 1) if _crc_ok(buf[:k])), 0)
                if n == 0:  # noise, or a frame cut short: drop a byte (a pty has no gaps)
                    del buf[0]
                    continue
                frame = bytes(buf[:n])
                del buf[:n]
                self._answer(frame)
                continue
            if len(buf) < n:
                return
            frame = bytes(buf[:n])
            if not _crc_ok(frame):
                self.crc_errors += 1
                del buf[0]  # drop one byte and try again (spec §2.11)
                continue
            del buf[:n]
            self._answer(frame)

    def _answer(self, frame: bytes) -> None:
        dev, fc = frame[0], frame[1]
        if dev not in (self.device_id, 0):
            return  # another device's request: silence
        self.requests += 1
        try:
            body = self._execute(fc, frame)
        except ModbusException as exc:
            body = bytes([fc | 0x80, exc.code])
        if dev == 0:
            return  # broadcast: applied, never answered
        self._send(frame, with_crc(bytes([dev]) + body))

    def _execute(self, fc: int, frame: bytes) -> bytes:
        h = self.handler
        if fc in (0x03, 0x04):
            address, count = struct.unpack_from(">HH", frame, 2)
            values = h.read(fc, address, count)
            return bytes([fc, 2 * len(values)]) + struct.pack(f">{len(values)}H", *values)
        if fc == 0x10:
            address, count, nbytes = struct.unpack_from(">HHB", frame, 2)
            if nbytes != 2 * count or count == 0:
                raise ModbusException(ILLEGAL_VALUE)
            h.write(address, list(struct.unpack_from(f">{count}H", frame, 7)))
            return bytes([fc]) + struct.pack(">HH", address, count)
        if fc == 0x17:
            r_addr, r_count, w_addr, w_count, nbytes = struct.unpack_from(">HHHHB", frame, 2)
            if nbytes != 2 * w_count or w_count == 0:
                raise ModbusException(ILLEGAL_VALUE)
            h.write(w_addr, list(struct.unpack_from(f">{w_count}H", frame, 11)))
            h.cycle()
            values = h.read(0x03, r_addr, r_count)
            return bytes([fc, 2 * len(values)]) + struct.pack(f">{len(values)}H", *values)
        raise ModbusException(ILLEGAL_FUNCTION)
