"""FT 300 force-torque sensor: one pyserial-asyncio-fast connection per sensor.

On connect the driver first listens: a sensor left streaming is stopped with a 0xFF jam
(spec §3.1, §3.5). It then reads firmware, serial number and production year over Modbus
(hand-written frames from :mod:`sdi_hw.drivers.robotiq.ft300_codec`, since one connection owns the
port), starts the stream (FC16 410 ← 0x0200) and feeds every byte to the stream decoder.

Each valid frame becomes an :class:`FTSample` stamped with host time: the latest one is kept,
and every :class:`Subscription` gets it. A watchdog raises :class:`FTStaleData` in every
subscriber (and emits a ``stale`` event) when no valid frame has come for ``stale_after_s``.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import serial
import serial_asyncio_fast

from sdi_hw.config.robotiq import FT300Config
from sdi_hw.drivers.robotiq.errors import (
    FTLinkLost,
    FTNotStreaming,
    FTStaleData,
    RobotiqError,
    RobotiqLinkError,
    RobotiqNoResponse,
    RobotiqProtocolError,
    RobotiqTimeout,
)
from sdi_hw.drivers.robotiq.ft300_codec import (
    FIRMWARE_REGISTER,
    SERIAL_REGISTER,
    STOP_JAM,
    YEAR_REGISTER,
    Identity,
    ModbusReplyError,
    RawFrame,
    StreamDecoder,
    decode_firmware,
    decode_serial,
    find_reply,
    parse_read_reply,
    read_holding_request,
    start_stream_request,
)

log = logging.getLogger(__name__)

#: Listening time to find out whether the sensor is already streaming: 6 frame periods.
SNIFF_S = 0.06
#: Silence that means the stream has stopped after a jam (spec §3.5: 100–150 ms).
QUIET_S = 0.1
#: Jams to try before giving up on stopping the stream (spec §3.5: "up to 5 times").
JAM_TRIES = 5
#: Time for the first valid frame after the start request (the ROS driver allows ~1 s).
STREAM_START_TIMEOUT_S = 1.0
#: Time for the transport to report closed after close() (it closes in an executor thread).
CLOSE_TIMEOUT_S = 2.0
#: Pause between reopen attempts after the port went away.
REOPEN_INTERVAL_S = 0.05
#: Bytes kept while not streaming (a Modbus reply is at most 256 bytes).
RX_LIMIT = 4096
#: A subscriber that falls this many samples behind loses the oldest ones.
SUBSCRIPTION_DEPTH = 256
#: ``tare()`` without a count averages until the mean's standard error is at most this on
#: every force axis (N) and torque axis (N·m), after at least ``TARE_MIN_SAMPLES`` readings
#: (at most ``tare_samples``). 0.05 N is a tenth of the guards' 0.5 N hysteresis; the FT 300's
#: ~0.1 N noise gets there in the minimum, 10 readings (0.1 s at 100 Hz), where a fixed 50
#: took 0.5 s before every guarded move.
TARE_MIN_SAMPLES = 10
TARE_SEM_N = 0.05
TARE_SEM_NM = 0.002

EventKind = Literal["stale", "fresh", "link_lost", "reconnected"]


@dataclass(frozen=True, slots=True)
class FTSample:
    """One wrench: host receive time (``time.monotonic``), tared and raw values, sequence."""

    t_host: float
    wrench: tuple[float, float, float, float, float, float]
    raw: tuple[float, float, float, float, float, float]
    seq: int

    @property
    def force(self) -> tuple[float, float, float]:
        return self.wrench[:3]

    @property
    def torque(self) -> tuple[float, float, float]:
        return self.wrench[3:]


@dataclass(frozen=True)
class FTEvent:
    kind: EventKind
    t_host: float
    detail: str = ""


class Subscription:
    """Samples in arrival order; ``get`` raises FTStaleData / FTLinkLost when the watchdog or
    the link says so (once per episode), then goes on with new samples."""

    def __init__(self, sensor: FT300, depth: int = SUBSCRIPTION_DEPTH) -> None:
        self._sensor = sensor
        self._items: deque[FTSample | Exception] = deque(maxlen=depth)
        self._ready = asyncio.Event()
        self.dropped = 0

    def _put(self, item: FTSample | Exception) -> None:
        if len(self._items) == self._items.maxlen:
            self.dropped += 1
        self._items.append(item)
        self._ready.set()

    async def get(self) -> FTSample:
        while not self._items:
            self._ready.clear()
            await self._ready.wait()
        item = self._items.popleft()
        if isinstance(item, Exception):
            raise item
        return item

    def __aiter__(self) -> Subscription:
        return self

    async def __anext__(self) -> FTSample:
        return await self.get()

    def close(self) -> None:
        self._sensor._subs.discard(self)

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _Protocol(asyncio.Protocol):
    def __init__(self, sensor: FT300) -> None:
        self.sensor = sensor
        self.closed: asyncio.Future[None] = asyncio.get_running_loop().create_future()

    def data_received(self, data: bytes) -> None:
        self.sensor._on_bytes(data)

    def connection_lost(self, exc: Exception | None) -> None:
        if not self.closed.done():
            self.closed.set_result(None)
        self.sensor._on_connection_lost(self, exc)


class FT300:
    """An FT 300 on one serial port (19200 8N1, device id 9)."""

    def __init__(self, config: FT300Config, *, auto_reconnect: bool = False) -> None:
        self.config = config
        #: Reopen the port by itself after an unplug (keeps trying until close()).
        self.auto_reconnect = auto_reconnect
        self._reconnect_task: asyncio.Task[None] | None = None
        self.decoder = StreamDecoder()
        self.identity: Identity | None = None
        self.latest: FTSample | None = None
        self.bias: tuple[float, ...] = (0.0,) * 6
        self.streaming = False
        self.stale = False
        self.link_up = False
        self._subs: set[Subscription] = set()
        self._listeners: list[Callable[[FTEvent], None]] = []
        self._transport: asyncio.Transport | None = None
        self._protocol: _Protocol | None = None
        self._rx = bytearray()
        self._rx_event = asyncio.Event()
        self._last_rx = 0.0
        self._last_valid = 0.0
        self._seq = 0
        self._timer: asyncio.TimerHandle | None = None
        self._closing = False

    # --- events -------------------------------------------------------------------------
    def add_listener(self, callback: Callable[[FTEvent], None]) -> None:
        """``callback(event)`` on stale / fresh / link_lost / reconnected."""
        self._listeners.append(callback)

    def _emit(self, kind: EventKind, detail: str = "") -> None:
        event = FTEvent(kind, time.monotonic(), detail)
        for cb in list(self._listeners):
            try:
                cb(event)
            except Exception:  # a listener's bug must not stop the stream
                log.exception("FT 300 event listener failed on %s", kind)

    def subscribe(self, depth: int = SUBSCRIPTION_DEPTH) -> Subscription:
        sub = Subscription(self, depth)
        self._subs.add(sub)
        return sub

    @property
    def crc_errors(self) -> int:
        return self.decoder.crc_errors

    # --- link ---------------------------------------------------------------------------
    async def connect(self) -> Identity:
        """Open the port, stop a stream left running, read the identity registers."""
        await self._open()
        await self._quiet_line()
        self.identity = await self.identify()
        return self.identity

    async def _open(self) -> None:
        loop = asyncio.get_running_loop()
        c = self.config
        self._closing = False
        try:
            transport, protocol = await serial_asyncio_fast.create_serial_connection(
                loop,
                lambda: _Protocol(self),
                c.port,
                baudrate=c.baudrate,
                bytesize=serial.EIGHTBITS,
                parity=serial.PARITY_NONE,
                stopbits=serial.STOPBITS_ONE,
                exclusive=True,
            )
        except (serial.SerialException, OSError) as exc:
            raise RobotiqLinkError(f"cannot open FT 300 port {c.port}: {exc}") from exc
        self._transport, self._protocol = transport, protocol  # type: ignore[assignment]
        self.link_up = True
        self.streaming = False
        self.decoder.reset()
        self._rx.clear()

    async def close(self) -> None:
        """Stop the stream if it runs (best effort) and close the port."""
        self._closing = True
        task, self._reconnect_task = self._reconnect_task, None
        if task is not None and task is not asyncio.current_task():
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
        if self.streaming and self.link_up:
            assert self._transport is not None
            self._transport.write(STOP_JAM)
        await self._close_transport()

    async def _close_transport(self) -> None:
        self._closing = True
        self._cancel_timer()
        self.streaming = False
        transport, protocol = self._transport, self._protocol
        self._transport = self._protocol = None
        if transport is not None and protocol is not None:
            transport.close()
            async with asyncio.timeout(CLOSE_TIMEOUT_S):
                await protocol.closed
        self.link_up = False

    async def __aenter__(self) -> FT300:
        await self.connect()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    def _on_connection_lost(self, protocol: _Protocol, exc: Exception | None) -> None:
        if protocol is not self._protocol:
            return  # an old connection we closed ourselves
        self._transport = self._protocol = None
        was_streaming = self.streaming
        self.link_up = False
        self.streaming = False
        self._cancel_timer()
        if self._closing:
            return
        err = FTLinkLost(f"FT 300 port {self.config.port} lost: {exc}")
        self._resume_stream = was_streaming
        for sub in list(self._subs):
            sub._put(err)
        self._emit("link_lost", str(exc))
        if self.auto_reconnect and self._reconnect_task is None:
            self._reconnect_task = asyncio.get_running_loop().create_task(
                self._reconnect_forever(), name="ft300-reconnect"
            )

    async def _reconnect_forever(self) -> None:
        try:
            while True:
                try:
                    await self.reconnect()
                    return
                except RobotiqError as exc:  # port still away, or not answering yet
                    log.warning("FT 300 reconnect failed, trying again: %s", exc)
                    await asyncio.sleep(REOPEN_INTERVAL_S)
        finally:
            if self._reconnect_task is asyncio.current_task():
                self._reconnect_task = None

    async def reconnect(self) -> Identity:
        """Reopen the same path (until reconnect_timeout_s), identify, restart the stream if it
        was running when the link went away."""
        resume = getattr(self, "_resume_stream", False) or self.streaming
        if self._transport is not None:
            await self._close_transport()
        deadline = time.monotonic() + self.config.reconnect_timeout_s
        while True:
            try:
                await self._open()
                break
            except RobotiqLinkError:
                if time.monotonic() > deadline:
                    raise
                await asyncio.sleep(REOPEN_INTERVAL_S)
        await self._quiet_line()
        self.identity = await self.identify()
        if resume:
            await self.start_stream()
        self._resume_stream = False
        self._emit("reconnected")
        return self.identity

    def _write(self, data: bytes) -> None:
        if self._transport is None or not self.link_up:
            raise FTLinkLost(f"FT 300 port {self.config.port} is not open")
        self._transport.write(data)

    # --- bytes in -------------------------------------------------------------------------
    def _on_bytes(self, data: bytes) -> None:
        now = time.monotonic()
        self._last_rx = now
        if not self.streaming:
            if len(self._rx) > RX_LIMIT:
                del self._rx[:-RX_LIMIT]  # noise while nobody asked: keep only the tail
            self._rx += data
            self._rx_event.set()
            return
        frames = self.decoder.feed(data)
        if frames:
            self._publish(frames, now)

    def _publish(self, frames: list[RawFrame], now: float) -> None:
        b = self.bias
        for frame in frames:
            raw = frame.wrench()
            self._seq += 1
            sample = FTSample(
                now,
                (
                    raw[0] - b[0],
                    raw[1] - b[1],
                    raw[2] - b[2],
                    raw[3] - b[3],
                    raw[4] - b[4],
                    raw[5] - b[5],
                ),
                raw,
                self._seq,
            )
            self.latest = sample
            for sub in self._subs:
                sub._put(sample)
        self._last_valid = now
        if self.stale:
            self.stale = False
            self._emit("fresh")
        if self._timer is None:
            self._arm_timer()

    # --- watchdog -------------------------------------------------------------------------
    def _arm_timer(self) -> None:
        loop = asyncio.get_running_loop()
        delay = self._last_valid + self.config.stale_after_s - time.monotonic()
        self._timer = loop.call_later(max(delay, 0.0) + 0.0005, self._check_stale)

    def _check_stale(self) -> None:
        self._timer = None
        if not self.streaming:
            return
        age = time.monotonic() - self._last_valid
        if age <= self.config.stale_after_s:
            self._arm_timer()
            return
        self.stale = True
        err = FTStaleData(
            f"no valid FT 300 frame for {age * 1000:.0f} ms "
            f"(limit {self.config.stale_after_s * 1000:.0f} ms; CRC errors so far "
            f"{self.decoder.crc_errors})"
        )
        for sub in list(self._subs):
            sub._put(err)
        self._emit("stale", str(err))

    def _cancel_timer(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    # --- Modbus (before streaming) --------------------------------------------------------
    async def _quiet_line(self) -> None:
        """If bytes arrive (a stream left running), jam 0xFF until the line stays quiet."""
        self._rx.clear()
        await asyncio.sleep(SNIFF_S)
        if not self._rx:
            return
        for _ in range(JAM_TRIES):
            self._write(STOP_JAM)
            self._rx.clear()
            await asyncio.sleep(QUIET_S)
            if time.monotonic() - self._last_rx >= QUIET_S:
                self._rx.clear()
                return
        raise RobotiqTimeout(f"FT 300 kept streaming after {JAM_TRIES} stop jams")

    async def _read_registers(self, address: int, count: int) -> list[int]:
        if self.streaming:
            raise FTNotStreaming("Modbus reads are impossible while the stream runs")
        dev = self.config.device_id
        request = read_holding_request(dev, address, count)
        for _attempt in range(self.config.modbus_retries + 1):
            self._rx.clear()
            self._write(request)
            try:
                async with asyncio.timeout(self.config.modbus_timeout_s):
                    while (found := find_reply(self._rx, dev, 0x03)) is None:
                        self._rx_event.clear()
                        await self._rx_event.wait()
            except TimeoutError:
                continue
            start, n = found
            try:
                return parse_read_reply(bytes(self._rx[start : start + n]), dev, count)
            except ModbusReplyError as exc:
                raise RobotiqProtocolError(f"FT 300 register {address}: {exc}") from exc
        raise RobotiqNoResponse(
            f"FT 300 did not answer a read of register {address} "
            f"({self.config.modbus_retries + 1} tries of {self.config.modbus_timeout_s} s)"
        )

    async def identify(self) -> Identity:
        firmware = decode_firmware(await self._read_registers(FIRMWARE_REGISTER, 3))
        serial_no = decode_serial(await self._read_registers(SERIAL_REGISTER, 4))
        (year,) = await self._read_registers(YEAR_REGISTER, 1)
        if not firmware.startswith("F"):
            raise RobotiqProtocolError(f"not an FT 300: firmware reads {firmware!r}")
        return Identity(serial_no, firmware, year)

    # --- stream ---------------------------------------------------------------------------
    async def start_stream(self) -> None:
        """FC16 410 ← 0x0200, then wait for the first valid frame (the acknowledgement is
        optional: spec §3.3)."""
        if self.streaming:
            return
        self.decoder.reset()
        first = self.subscribe(depth=1)
        try:
            self._write(start_stream_request(self.config.device_id))
            self.streaming = True
            self._last_valid = time.monotonic()
            self.stale = False
            self._arm_timer()
            try:
                async with asyncio.timeout(STREAM_START_TIMEOUT_S):
                    while True:
                        try:
                            await first.get()
                            return
                        except FTStaleData:
                            continue
            except TimeoutError:
                self.streaming = False
                self._cancel_timer()
                raise RobotiqTimeout(
                    f"no valid stream frame within {STREAM_START_TIMEOUT_S} s of the start request"
                ) from None
        finally:
            first.close()

    async def stop_stream(self) -> None:
        """Jam 0xFF until the line is quiet, then back to Modbus."""
        if not self.streaming:
            return
        self.streaming = False
        self._cancel_timer()
        self._rx.clear()
        self._last_rx = time.monotonic()
        for _ in range(JAM_TRIES):
            self._write(STOP_JAM)
            await asyncio.sleep(QUIET_S)
            if time.monotonic() - self._last_rx >= QUIET_S:
                self._rx.clear()
                return
        raise RobotiqTimeout(f"FT 300 kept streaming after {JAM_TRIES} stop jams")

    async def tare(self, samples: int | None = None) -> tuple[float, ...]:
        """Average raw readings and use the mean as the bias (host zeroing, spec §3.7).
        Returns the bias.

        With ``samples``: exactly the next ``samples`` readings. Without: until the mean is
        known well enough — its standard error at most ``TARE_SEM_N`` on every force axis and
        ``TARE_SEM_NM`` on every torque axis, after at least ``TARE_MIN_SAMPLES`` readings —
        and at most ``config.tare_samples``. A quiet sensor at rest is zeroed in 0.1 s; a
        noisy one, or a load still settling after a move (which spreads the readings),
        averages longer.
        """
        fixed = samples is not None
        n_max = int(samples) if samples is not None else self.config.tare_samples
        n_min = n_max if fixed else min(TARE_MIN_SAMPLES, n_max)
        if not self.streaming:
            raise FTNotStreaming("tare needs the stream running")
        # Sums of the readings shifted by the first one (no cancellation in the variance).
        ref: tuple[float, ...] | None = None
        acc = [0.0] * 6
        acc2 = [0.0] * 6
        n = 0
        with self.subscribe(depth=n_max + 16) as sub:
            async with asyncio.timeout(n_max * 0.01 * 3 + 0.5):
                while n < n_max:
                    raw = (await sub.get()).raw
                    if ref is None:
                        ref = tuple(raw)
                    for i in range(6):
                        d = raw[i] - ref[i]
                        acc[i] += d
                        acc2[i] += d * d
                    n += 1
                    if n >= n_min and not fixed and self._tare_settled(acc, acc2, n):
                        break
        assert ref is not None
        self.bias = tuple(r + a / n for r, a in zip(ref, acc, strict=True))
        return self.bias

    @staticmethod
    def _tare_settled(acc: list[float], acc2: list[float], n: int) -> bool:
        """The standard error of the mean within ``TARE_SEM_N`` / ``TARE_SEM_NM``."""
        if n < 2:
            return False
        for i in range(6):
            var = max(acc2[i] - acc[i] * acc[i] / n, 0.0) / (n - 1)
            if var / n > (TARE_SEM_N if i < 3 else TARE_SEM_NM) ** 2:
                return False
        return True
