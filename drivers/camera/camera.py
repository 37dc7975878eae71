"""The asyncio face of the capture thread: wait for the next frame without blocking the loop."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable

from sdi_hw.config.camera import CameraConfig
from sdi_hw.drivers.camera.capture import CaptureStats, Frame, FrameGrabber
from sdi_hw.drivers.camera.errors import CameraStalled


class Camera:
    """Start/stop the capture thread and hand out frames newer than the last one seen.

    Use as ``async with Camera(cfg) as cam: frame = await cam.next_frame()``.
    """

    def __init__(self, cfg: CameraConfig, source: str | None = None) -> None:
        self.cfg = cfg
        self._grabber = FrameGrabber(cfg, source, on_frame=self._from_thread)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._new = asyncio.Event()
        #: ``time.monotonic()`` when streaming last started (None before the first start).
        self.started_at: float | None = None

    @property
    def source(self) -> str:
        return self._grabber.source

    @property
    def stats(self) -> CaptureStats:
        return self._grabber.stats

    @property
    def backend(self) -> str:
        return self._grabber.backend

    @property
    def frame_timeout_s(self) -> float:
        """How long :meth:`next_frame` waits by default: one stall plus one reopen."""
        return self.cfg.stall_timeout_s + self.cfg.open_timeout_s + self.cfg.reconnect_max_s

    @property
    def streaming(self) -> bool:
        """Started and not stopped (the capture thread runs, opening or reading)."""
        return self._grabber.running

    async def start(self) -> None:
        """Start streaming (again): a camera that is only needed now and then is stopped in
        between, so that neither it nor the host decodes frames nobody looks at."""
        self._loop = asyncio.get_running_loop()
        if not self._grabber.running:
            self.started_at = time.monotonic()
        self._grabber.start()

    async def stop(self) -> None:
        # Joining waits for a blocked read() to time out: do it off the loop.
        await asyncio.to_thread(self._grabber.stop)
        self._loop = None

    async def __aenter__(self) -> Camera:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    def latest(self) -> Frame | None:
        """The newest frame (possibly one already seen), or None before the first."""
        return self._grabber.latest()

    def age_s(self) -> float | None:
        """Seconds since the newest frame arrived (None before the first)."""
        f = self._grabber.latest()
        return None if f is None else time.monotonic() - f.stamp

    async def next_frame(self, after_seq: int = 0, timeout_s: float | None = None) -> Frame:
        """The newest frame with ``seq > after_seq``; :class:`CameraStalled` if none in time."""
        wait = self.frame_timeout_s if timeout_s is None else timeout_s
        try:
            async with asyncio.timeout(wait):
                while True:
                    self._new.clear()
                    f = self._grabber.latest()
                    if f is not None and f.seq > after_seq:
                        return f
                    await self._new.wait()
        except TimeoutError:
            err = self._grabber.stats.last_error or "no frame yet"
            raise CameraStalled(
                f"camera {self.source}: no new frame in {wait:.1f} s ({err})"
            ) from None

    async def wait_for(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        """Wait (off the loop) until ``predicate()`` holds after a frame, open or stall."""
        return await asyncio.to_thread(self._grabber.wait_for, predicate, timeout_s)

    def _from_thread(self, frame: Frame) -> None:
        loop = self._loop
        if loop is None:
            return
        try:
            loop.call_soon_threadsafe(self._new.set)
        except RuntimeError:  # the loop closed under us: nobody is waiting any more
            pass
