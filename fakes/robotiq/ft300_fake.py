"""A fake FT 300 on a pseudo-terminal: Modbus registers, then the 100 Hz stream (spec §3).

The stream encoder here is written from the spec on its own (it does not import the driver's
codec). The wrench is ``world.wrist_wrench()`` plus a fixed bias and Gaussian noise. A run of
``stop_run`` 0xFF bytes stops the stream; leftover 0xFF bytes are skipped before Modbus.

Fault hooks: ``corrupt_frames`` (flip a CRC byte), ``drop_bytes`` (remove bytes from the next
frame), ``stall(s)`` (no frames), ``tricky_every`` (put 200.00 N = bytes ``20 4E`` in Fx
every n-th frame), ``unplug`` / ``replug``.
"""

from __future__ import annotations

import asyncio
import struct
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from sdi_hw.fakes.robotiq.errors import ModbusException
from sdi_hw.fakes.robotiq.pty_port import PtyPort, wire_time_s, write_at
from sdi_hw.fakes.robotiq.rtu_slave import ILLEGAL_ADDRESS, RegisterHandler, RtuSlave, crc16
from sdi_hw.fakes.world.base import CellWorld
from sdi_hw.fakes.world.kinematic import KinematicWorld

PERIOD_S = 0.01  # 100 Hz (spec §3.4)
#: Consecutive 0xFF bytes that stop the stream (spec §3.5 [ASSUMED] "my fake uses 20").
STOP_RUN = 20
#: Noise at rest (spec §3.7): about 0.1 N and 0.004 N·m.
NOISE = (0.1, 0.1, 0.1, 0.004, 0.004, 0.004)
FORCE_COUNTS, TORQUE_COUNTS = 100.0, 1000.0
#: The fake's bias unless told (N, N·m): a real sensor's is never zero.
DEFAULT_BIAS = (0.8, -0.5, 2.0, 0.02, -0.01, 0.005)


def _s16(value: float, scale: float) -> int:
    return int(np.clip(round(value * scale), -32768, 32767))


def stream_frame(wrench: list[float] | np.ndarray) -> bytes:
    """``20 4E`` + Fx Fy Fz (0.01 N) Mx My Mz (0.001 N·m), int16 little endian, + CRC."""
    counts = [_s16(wrench[i], FORCE_COUNTS) for i in range(3)]
    counts += [_s16(wrench[i], TORQUE_COUNTS) for i in range(3, 6)]
    body = b"\x20\x4e" + struct.pack("<6h", *counts)
    return body + struct.pack("<H", crc16(body))


def _chars(text: str) -> tuple[int, int]:
    b = text.encode("ascii")
    return b[0] << 8 | b[1], b[2]


class FT300Registers(RegisterHandler):
    """Holding registers 180–185, 190–192, 410, 500–502, 510–514 (spec §3.2)."""

    def __init__(self, fake: FakeFT300) -> None:
        self.fake = fake

    def read(self, function: int, address: int, count: int) -> list[int]:
        if function != 0x03:
            raise ModbusException(1)
        table = self.fake.register_table()
        out = []
        for a in range(address, address + count):
            if a not in table:
                raise ModbusException(ILLEGAL_ADDRESS)
            out.append(table[a])
        return out

    def write(self, address: int, values: list[int]) -> None:
        if address != 410 or len(values) != 1:
            raise ModbusException(ILLEGAL_ADDRESS)
        self.fake.output_select = values[0]


class FakeFT300:
    """``async with FakeFT300() as fake: fake.port`` is the path a client opens."""

    def __init__(
        self,
        world: CellWorld | None = None,
        *,
        device_id: int = 9,
        baudrate: int = 19200,
        wire_timing: bool = False,
        boot_stream: bool = False,
        bias: tuple[float, ...] = DEFAULT_BIAS,
        noise: tuple[float, ...] = NOISE,
        seed: int = 300,
        serial_number: int = 1234,
        firmware: str = "FTS-1.0.4",
        production_year: int = 2019,
        link: str | Path | None = None,
    ) -> None:
        self.world = world if world is not None else KinematicWorld()
        self.device_id = device_id
        self.baudrate = baudrate
        self.wire_timing = wire_timing
        self.boot_stream = boot_stream
        self.bias = np.array(bias, float)
        self.noise = np.array(noise, float)
        self._rng = np.random.default_rng(seed)
        self.serial_number = serial_number
        self.firmware = firmware
        self.production_year = production_year
        self.output_select = 0
        self.port_io = PtyPort(self._on_data, link=link)
        self.streaming = False
        self.frames_sent = 0
        #: Set each time a run of 0xFF stops the stream (tests wait on it).
        self.stopped_by_jam = asyncio.Event()
        self._ff_run = 0
        self._thread: threading.Thread | None = None
        self._stop_stream = threading.Event()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._slave: RtuSlave | None = None
        self._pending: set[asyncio.TimerHandle] = set()
        # fault hooks
        self.corrupt_frames = 0
        self.drop_bytes = 0
        self.tricky_every = 0
        self._stall_until = 0.0
        #: Called as ``on_frame(seq, wrench, t_after_write)`` for each frame written (benchmarks).
        self.on_frame: Callable[[int, np.ndarray, float], None] | None = None
        self.wrench_override: Callable[[int], np.ndarray] | None = None
        #: The longest time between two frames of one stream (s): a real FT 300 keeps its
        #: 10 ms; here a starved host shows as gaps (the driver's stale watchdog sees them).
        self.longest_gap_s = 0.0
        self._last_frame_t: float | None = None

    # --- lifecycle ----------------------------------------------------------------------
    async def start(self) -> str:
        self._loop = asyncio.get_running_loop()
        self._slave = RtuSlave(FT300Registers(self), self.device_id, self._reply, self._loop.time)
        self._slave.skip_leading = 0xFF
        path = self.port_io.open()
        self._stop_stream.clear()
        self._thread = threading.Thread(
            target=self._stream_loop, name="fake-ft300-stream", daemon=True
        )
        self._thread.start()
        if self.boot_stream:
            self.streaming = True
        return path

    async def stop(self) -> None:
        if self._thread is not None:
            self._stop_stream.set()
            await asyncio.to_thread(self._thread.join, 1.0)
            self._thread = None
        for handle in self._pending:
            handle.cancel()
        self._pending.clear()
        self.port_io.close()

    async def __aenter__(self) -> FakeFT300:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    @property
    def port(self) -> str:
        return self.port_io.path

    # --- registers ------------------------------------------------------------------------
    def _wrench(self, seq: int) -> np.ndarray:
        if self.wrench_override is not None:
            return self.wrench_override(seq)
        w = np.asarray(self.world.wrist_wrench(), float) + self.bias
        return w + self._rng.normal(0.0, 1.0, 6) * self.noise

    def register_table(self) -> dict[int, int]:
        w = self._wrench(self.frames_sent)
        table = {180 + i: _s16(w[i], FORCE_COUNTS) & 0xFFFF for i in range(3)}
        table |= {183 + i: _s16(w[3 + i], TORQUE_COUNTS) & 0xFFFF for i in range(3)}
        table |= {190: 0, 191: 0, 192: 1000, 410: self.output_select}  # 1 g along z at rest
        fw_chars, fw = self.firmware.split("-")
        a, b, c = (int(x) for x in fw.split("."))
        hi, lo = _chars(fw_chars)
        table |= {500: hi, 501: lo << 8 | a, 502: b << 8 | c}
        hi, lo = _chars("FTS")
        table |= {510: hi, 511: lo << 8, 512: self.serial_number & 0xFFFF}
        table |= {513: self.serial_number >> 16, 514: self.production_year}
        return table

    # --- wire -----------------------------------------------------------------------------
    def _on_data(self, data: bytes) -> None:
        assert self._slave is not None
        if self.streaming:
            for byte in data:  # while streaming only a 0xFF run matters (spec §3.5)
                self._ff_run = self._ff_run + 1 if byte == 0xFF else 0
                if self._ff_run >= STOP_RUN:
                    self.streaming = False
                    self._ff_run = 0
                    self.stopped_by_jam.set()
            return
        self._slave.feed(data)

    def _reply(self, request: bytes, reply: bytes) -> None:
        assert self._loop is not None
        start = request[1] == 0x10 and self.output_select == 0x0200
        if start:
            self.output_select = 0
        delay = wire_time_s(len(request) + len(reply), self.baudrate) if self.wire_timing else 0.0
        if delay:
            box: list[asyncio.TimerHandle] = []
            when = self._loop.time() + delay
            box.append(write_at(self._loop, when, lambda: self._write_later(reply, start, box)))
            self._pending.add(box[0])
        else:
            self._write_later(reply, start, None)

    def _write_later(self, reply: bytes, start: bool, box: list | None) -> None:
        if box:
            self._pending.discard(box[0])
        self.port_io.write(reply)
        if start:
            self.streaming = True  # acknowledge, then stream (spec §3.9)

    def _stream_loop(self) -> None:
        """The 100 Hz stream on its own thread, on absolute deadlines (as the sensor's own MCU
        keeps them), not on the event loop: the simulated cell's loop also runs the UR
        controller's 500 Hz cycles and the gripper, and on a loaded host it stalled for 0.3 s
        at a time (lid trial #5 at two trials' load: the controller's longest stall 308 ms,
        the frames' longest gap 309 ms, the driver's 250 ms stale watchdog tripped) while the
        world's stepping thread kept every deadline (0 overruns). A write is one os.write on
        the pty (the GIL is released), the same bytes as before."""
        next_t = time.monotonic()
        while not self._stop_stream.is_set():
            next_t += PERIOD_S
            delay = next_t - time.monotonic()
            if delay < -PERIOD_S:
                next_t = time.monotonic()  # fell far behind (busy machine): restart the schedule
            if delay > 0 and self._stop_stream.wait(delay):
                return
            if not self.streaming or not self.port_io.is_open:
                self._last_frame_t = None  # a new stream starts a new gap count
                continue
            if time.monotonic() < self._stall_until:
                continue
            try:
                self._send_frame()
            except OSError:  # the pty closed under us (unplug, stop): the next round sees it
                continue
            now = time.monotonic()
            if self._last_frame_t is not None:
                self.longest_gap_s = max(self.longest_gap_s, now - self._last_frame_t)
            self._last_frame_t = now

    def _send_frame(self) -> None:
        seq = self.frames_sent
        wrench = self._wrench(seq)
        if self.tricky_every and seq % self.tricky_every == 0:
            wrench = wrench.copy()
            wrench[0] = 200.0  # 0x4E20: the header bytes inside the payload (spec §3.6)
        frame = stream_frame(wrench)
        if self.corrupt_frames > 0:
            self.corrupt_frames -= 1
            frame = frame[:14] + bytes([frame[14] ^ 0x5A]) + frame[15:]
        if self.drop_bytes > 0:
            n = min(self.drop_bytes, 15)
            self.drop_bytes = 0
            frame = frame[:5] + frame[5 + n :]
        self.port_io.write(frame)
        self.frames_sent += 1
        if self.on_frame is not None:
            self.on_frame(seq, wrench, self._loop.time() if self._loop else 0.0)

    # --- fault hooks ------------------------------------------------------------------------
    def stall(self, seconds: float) -> None:
        """Send no frames for ``seconds`` (a stuck sensor or a cable that pauses)."""
        assert self._loop is not None
        self._stall_until = self._loop.time() + seconds

    def noisy(self, scale: float = 10.0) -> None:
        """Multiply the sensor noise by ``scale`` from now on (a loose cable, a bad ground;
        ``noisy(1.0)`` after ``noisy(s)`` does not undo it: ``noisy(1 / s)`` does)."""
        if not scale > 0:
            raise ValueError(f"noise scale {scale!r}: above 0")
        self.noise = self.noise * float(scale)

    def unplug(self) -> None:
        self.streaming = False
        self.port_io.unplug()

    def replug(self, *, streaming: bool = False) -> str:
        """A fresh pty; ``streaming`` models a sensor that comes back still streaming."""
        path = self.port_io.replug()
        self.streaming = streaming
        return path
