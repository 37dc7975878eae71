"""Frame capture: OpenCV ``VideoCapture`` in a thread that keeps only the newest frame.

A source is a V4L2 device (``/dev/videoN``, a ``/dev/v4l/by-id/...`` path or an index) or a
stream URL (``http://``, ``https://``, ``rtsp://``; opened through FFmpeg, so an IP camera
and the webcam fake take the same path). ``read()`` blocks, so it runs in its own thread; the
newest frame, its sequence number and its arrival time (``time.monotonic()``) are handed over
under a lock, and older frames are dropped, never queued.

A stall (``read()`` fails or times out: FFmpeg honours ``CAP_PROP_READ_TIMEOUT_MSEC``) closes
the capture and reopens it with a doubling back-off.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import cast

import cv2
import numpy as np
from numpy.typing import NDArray

from sdi_hw.config.camera import CameraConfig
from sdi_hw.drivers.camera.errors import CameraOpenError, CameraSourceError

log = logging.getLogger(__name__)

STREAM_SCHEMES = ("http://", "https://", "rtsp://")
#: V4L2 auto-exposure values (``CAP_PROP_AUTO_EXPOSURE``): 1 = manual, 3 = aperture priority.
V4L2_EXPOSURE_MANUAL, V4L2_EXPOSURE_AUTO = 1, 3


@dataclass(frozen=True)
class Frame:
    """One captured frame: ``image`` is BGR ``uint8`` (H, W, 3)."""

    seq: int
    stamp: float  # time.monotonic() of arrival minus the configured transport latency
    image: NDArray[np.uint8] = field(repr=False)

    @property
    def size(self) -> tuple[int, int]:
        return int(self.image.shape[1]), int(self.image.shape[0])


def parse_source(source: str) -> tuple[str | int, int]:
    """The VideoCapture argument and backend for a source string."""
    s = source.strip()
    if s.isdigit():
        return int(s), cv2.CAP_V4L2
    if s.startswith("/dev/"):
        return s, cv2.CAP_V4L2
    if s.lower().startswith(STREAM_SCHEMES):
        return s, cv2.CAP_FFMPEG
    raise CameraSourceError(
        f"camera source {source!r}: expected /dev/videoN, a device index, or an "
        f"{'/'.join(x.rstrip(':/') for x in STREAM_SCHEMES)} URL"
    )


def open_capture(cfg: CameraConfig, source: str | None = None) -> cv2.VideoCapture:
    """Open the source with the configured settings; raise :class:`CameraOpenError` if not."""
    src = source if source is not None else cfg.source
    arg, api = parse_source(src)
    if api == cv2.CAP_FFMPEG:
        params = [
            cv2.CAP_PROP_OPEN_TIMEOUT_MSEC,
            int(cfg.open_timeout_s * 1000),
            cv2.CAP_PROP_READ_TIMEOUT_MSEC,
            int(cfg.stall_timeout_s * 1000),
        ]
        cap = cv2.VideoCapture(arg, api, params)
    else:
        cap = cv2.VideoCapture(arg, api)
        if cap.isOpened():
            _configure_v4l2(cap, cfg, src)
    if not cap.isOpened():
        cap.release()
        raise CameraOpenError(f"cannot open camera source {src!r}")
    return cap


def _configure_v4l2(cap: cv2.VideoCapture, cfg: CameraConfig, source: str) -> list[str]:
    """FOURCC first (UVC cameras give 1080p at full rate only as MJPG), then size, rate, focus
    and exposure where the device allows; returns (and logs) the settings it refused."""
    wanted: list[tuple[str, int, float]] = [
        ("fourcc", cv2.CAP_PROP_FOURCC, cv2.VideoWriter.fourcc(*cfg.fourcc[:4].ljust(4))),
        ("width", cv2.CAP_PROP_FRAME_WIDTH, cfg.intrinsics.width),
        ("height", cv2.CAP_PROP_FRAME_HEIGHT, cfg.intrinsics.height),
        ("fps", cv2.CAP_PROP_FPS, cfg.fps),
        ("buffersize", cv2.CAP_PROP_BUFFERSIZE, 1),
        ("autofocus", cv2.CAP_PROP_AUTOFOCUS, 1 if cfg.autofocus else 0),
    ]
    if cfg.focus is not None and not cfg.autofocus:
        wanted.append(("focus", cv2.CAP_PROP_FOCUS, cfg.focus))
    if cfg.exposure is not None:
        wanted.append(("auto_exposure", cv2.CAP_PROP_AUTO_EXPOSURE, V4L2_EXPOSURE_MANUAL))
        wanted.append(("exposure", cv2.CAP_PROP_EXPOSURE, cfg.exposure))
    else:
        wanted.append(("auto_exposure", cv2.CAP_PROP_AUTO_EXPOSURE, V4L2_EXPOSURE_AUTO))
    refused = [name for name, prop, value in wanted if not cap.set(prop, value)]
    got = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    if got != (cfg.intrinsics.width, cfg.intrinsics.height):
        refused.append(f"size (device gives {got[0]}×{got[1]})")
    if refused:
        log.warning("camera %s refused: %s", source, ", ".join(refused))
    return refused


@dataclass
class CaptureStats:
    """Counters for health reports."""

    frames: int = 0
    opens: int = 0
    stalls: int = 0
    open_failures: int = 0
    last_error: str = ""


class FrameGrabber:
    """Owns the capture thread; :meth:`latest` and :meth:`wait_newer` are thread-safe.

    ``on_frame`` (if given) is called from the capture thread after each new frame; the
    asyncio side uses it to wake waiters with ``loop.call_soon_threadsafe``.
    """

    def __init__(
        self,
        cfg: CameraConfig,
        source: str | None = None,
        *,
        opener: Callable[[CameraConfig, str | None], cv2.VideoCapture] = open_capture,
        on_frame: Callable[[Frame], None] | None = None,
    ) -> None:
        self.cfg = cfg
        self.source = source if source is not None else cfg.source
        parse_source(self.source)  # fail now on a malformed source, not in the thread
        self._opener = opener
        self._on_frame = on_frame
        self._cond = threading.Condition()
        self._frame: Frame | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.stats = CaptureStats()
        self.backend = ""
        self._seq = 0  # frames keep counting up across stop/start: "newer" stays meaningful

    @property
    def running(self) -> bool:
        return self._thread is not None

    def start(self) -> None:
        """Start streaming; a restarted stream begins with no frame (the last one is old)."""
        if self._thread is not None:
            return
        with self._cond:
            self._frame = None
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="camera-capture", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop and join (returns within one read timeout at worst)."""
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def latest(self) -> Frame | None:
        with self._cond:
            return self._frame

    def wait_newer(self, seq: int, timeout: float) -> Frame | None:
        """The newest frame once its seq exceeds ``seq``; None after ``timeout`` seconds."""
        with self._cond:
            self._cond.wait_for(
                lambda: self._stop.is_set() or (self._frame is not None and self._frame.seq > seq),
                timeout,
            )
            f = self._frame
            return f if f is not None and f.seq > seq else None

    def wait_for(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Block until ``predicate()`` holds (re-checked on every frame, open and stall)."""
        with self._cond:
            return self._cond.wait_for(predicate, timeout)

    def _changed(self) -> None:
        with self._cond:
            self._cond.notify_all()

    # --- thread ---------------------------------------------------------------------------
    def _run(self) -> None:
        backoff = self.cfg.reconnect_min_s
        while not self._stop.is_set():
            try:
                cap = self._opener(self.cfg, self.source)
            except Exception as exc:  # any open failure is recorded and retried
                self.stats.open_failures += 1
                self.stats.last_error = str(exc)
                self._changed()
                self._stop.wait(backoff)
                backoff = min(backoff * 2, self.cfg.reconnect_max_s)
                continue
            self.stats.opens += 1
            self.backend = cap.getBackendName()
            self._changed()
            try:
                while not self._stop.is_set():
                    ok, image = cap.read()
                    arrived = time.monotonic()
                    if not ok or image is None:
                        self.stats.stalls += 1
                        self.stats.last_error = "read failed or timed out (stall)"
                        self._changed()
                        break
                    backoff = self.cfg.reconnect_min_s
                    self._seq += 1
                    if image.ndim == 2:
                        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
                    # OpenCV's stubs type every image as a generic array; capture gives uint8.
                    bgr = cast(NDArray[np.uint8], image)
                    frame = Frame(self._seq, arrived - self.cfg.latency_offset_s, bgr)
                    with self._cond:
                        self._frame = frame
                        self.stats.frames += 1
                        self._cond.notify_all()
                    if self._on_frame is not None:
                        self._on_frame(frame)
            finally:
                cap.release()
            if not self._stop.is_set():
                self._stop.wait(backoff)
                backoff = min(backoff * 2, self.cfg.reconnect_max_s)
