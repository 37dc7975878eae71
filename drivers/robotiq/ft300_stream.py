"""The FT 300's frame stream on the host: decoded frames become tared :class:`FTSample`s for
every :class:`Subscription`, events go to listeners, and a watchdog raises :class:`FTStaleData`
in every subscriber (and emits a ``stale`` event) when no valid frame has come for
``stale_after_s``.

Each valid frame is stamped with host time on arrival; the latest one is kept.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

from sdi_hw.drivers.robotiq.errors import FTStaleData
from sdi_hw.drivers.robotiq.ft300_codec import RawFrame, StreamDecoder

log = logging.getLogger(__name__)

#: A subscriber that falls this many samples behind loses the oldest ones.
SUBSCRIPTION_DEPTH = 256

EventKind = Literal["stale", "fresh", "link_lost", "reconnected"]

Wrench = tuple[float, float, float, float, float, float]


@dataclass(frozen=True, slots=True)
class FTSample:
    """One wrench: host receive time (``time.monotonic``), tared and raw values, sequence."""

    t_host: float
    wrench: Wrench
    raw: Wrench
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

    def __init__(self, stream: FrameStream, depth: int = SUBSCRIPTION_DEPTH) -> None:
        self._stream = stream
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
        self._stream.unsubscribe(self)

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class FrameStream:
    """Stream bytes in, samples and events out; ``running`` while the sensor streams."""

    def __init__(self, stale_after_s: float) -> None:
        self.stale_after_s = stale_after_s
        self.decoder = StreamDecoder()
        self.running = False
        self.stale = False
        self.latest: FTSample | None = None
        self.bias: tuple[float, ...] = (0.0,) * 6
        self._subs: set[Subscription] = set()
        self._listeners: list[Callable[[FTEvent], None]] = []
        self._last_valid = 0.0
        self._seq = 0
        self._timer: asyncio.TimerHandle | None = None

    # --- subscribers and listeners ----------------------------------------------------------
    def subscribe(self, depth: int = SUBSCRIPTION_DEPTH) -> Subscription:
        sub = Subscription(self, depth)
        self._subs.add(sub)
        return sub

    def unsubscribe(self, sub: Subscription) -> None:
        self._subs.discard(sub)

    def fail(self, err: Exception) -> None:
        """Raise ``err`` in every subscriber (at its next ``get``)."""
        for sub in list(self._subs):
            sub._put(err)

    def add_listener(self, callback: Callable[[FTEvent], None]) -> None:
        self._listeners.append(callback)

    def emit(self, kind: EventKind, detail: str = "") -> None:
        event = FTEvent(kind, time.monotonic(), detail)
        for cb in list(self._listeners):
            try:
                cb(event)
            except Exception:  # a listener's bug must not stop the stream
                log.exception("FT 300 event listener failed on %s", kind)

    # --- running ------------------------------------------------------------------------
    def begin(self) -> None:
        """The start request went out: fresh from now, the watchdog armed."""
        self.running = True
        self._last_valid = time.monotonic()
        self.stale = False
        self._arm_timer()

    def end(self) -> None:
        """Not streaming any more (stopped, closed or lost): the watchdog off."""
        self.running = False
        self._cancel_timer()

    def feed(self, data: bytes, now: float) -> None:
        """Stream bytes received at ``now``."""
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
            self.emit("fresh")
        if self._timer is None:
            self._arm_timer()

    # --- watchdog -------------------------------------------------------------------------
    def _arm_timer(self) -> None:
        loop = asyncio.get_running_loop()
        delay = self._last_valid + self.stale_after_s - time.monotonic()
        self._timer = loop.call_later(max(delay, 0.0) + 0.0005, self._check_stale)

    def _check_stale(self) -> None:
        self._timer = None
        if not self.running:
            return
        age = time.monotonic() - self._last_valid
        if age <= self.stale_after_s:
            self._arm_timer()
            return
        self.stale = True
        err = FTStaleData(
            f"no valid FT 300 frame for {age * 1000:.0f} ms "
            f"(limit {self.stale_after_s * 1000:.0f} ms; CRC errors so far "
            f"{self.decoder.crc_errors})"
        )
        self.fail(err)
        self.emit("stale", str(err))

    def _cancel_timer(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
