"""The webcam fake: a render loop over the world plus the MJPEG server, with fault hooks."""

from __future__ import annotations

import json
import threading
import time
import urllib.parse
from collections import deque

import cv2
import numpy as np

from sdi_hw.fakes.webcam.faults import WebcamFaults
from sdi_hw.fakes.webcam.mjpeg import EncodedFrame, FrameBoard, MjpegServer
from sdi_hw.fakes.webcam.render import Image, RenderSettings, TagRenderer
from sdi_hw.fakes.world.base import Array, CellWorld
from sdi_hw.fakes.world.kinematic import KinematicWorld

DEFAULT_FPS = 15.0
JPEG_QUALITY = 90
#: Frame-stamp strip: this many bits of the sequence number, one square block per bit.
STAMP_BITS = 24
STAMP_BLOCK_PX = 16
#: Ground truth kept for this many recent frames (benchmarks look frames up by seq).
TRUTH_HISTORY = 256


class WebcamFake:
    """Renders ``world``'s tags at ``fps`` and serves them at :attr:`url`, while somebody
    watches (a stream or a snapshot is open: no client, no rendering).

    With ``stamp_frames`` the frame's sequence number is drawn as a strip of black and white
    16-px blocks along the top-left edge, so a client can tell which rendered frame it got
    (benchmarks use it to measure latency against :meth:`truth`).
    """

    def __init__(
        self,
        world: CellWorld | None = None,
        settings: RenderSettings | None = None,
        *,
        fps: float = DEFAULT_FPS,
        port: int = 0,
        jpeg_quality: int = JPEG_QUALITY,
        stamp_frames: bool = False,
        seed: int = 0,
    ) -> None:
        if not 0 < fps <= 120:
            raise ValueError(f"fps must be in (0, 120], got {fps}")
        self.world = world if world is not None else KinematicWorld()
        self.settings = settings or RenderSettings()
        self.renderer = TagRenderer(self.settings, seed=seed)
        self.faults = WebcamFaults()
        self.fps = fps
        self.jpeg_quality = jpeg_quality
        self.stamp_frames = stamp_frames
        self.board = FrameBoard()
        self.server = MjpegServer(
            self.board,
            port=port,
            may_send=lambda: not self.faults.stalled,
            drop_generation=lambda: self.faults.drop_generation,
            faults=self._fault_request,
        )
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._seq = 0
        self._truth: deque[tuple[int, float, dict[int, Array]]] = deque(maxlen=TRUTH_HISTORY)
        self._truth_lock = threading.Lock()

    @property
    def url(self) -> str:
        return self.server.url

    def start(self) -> WebcamFake:
        self.server.start()
        self._thread = threading.Thread(target=self._loop, name="webcam-render", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        self.server.stop()

    def __enter__(self) -> WebcamFake:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def truth(self, seq: int | None = None) -> tuple[int, float, dict[int, Array]] | None:
        """(seq, rendered_at, {tag id: T_cam_tag}) of frame ``seq`` (or the newest)."""
        with self._truth_lock:
            if not self._truth:
                return None
            if seq is None:
                return self._truth[-1]
            for item in reversed(self._truth):
                if item[0] == seq:
                    return item
            return None

    def _fault_request(self, query: str) -> bytes:
        self.faults.apply_query(urllib.parse.parse_qs(query, strict_parsing=bool(query)))
        return json.dumps(self.faults.state()).encode()

    def render_once(self) -> tuple[Image, dict[int, Array]]:
        """One frame from the world now, with the faults applied (also used by benchmarks)."""
        f = self.faults
        bodies = self.world.tagged_bodies()
        return self.renderer.render(
            self.world.camera_pose(),
            bodies,
            shown_id={b.tag_id: f.shown_id(b.tag_id) for b in bodies},
            occluded={b.tag_id for b in bodies if f.is_occluded(b.tag_id)},
            black=f.is_black,
            boards=self.world.boards(),
        )

    # --- render thread --------------------------------------------------------------------
    def _loop(self) -> None:
        period = 1.0 / self.fps
        next_t = time.monotonic()
        while not self._stop.is_set():
            if not self.server.watched:
                # like a UVC camera, streams only while a client has the stream open
                self._stop.wait(period / 4)
                next_t = time.monotonic()
                continue
            if not self.faults.stalled:
                rendered_at = time.monotonic()
                img, truth = self.render_once()
                self._seq += 1
                if self.stamp_frames:
                    draw_stamp(img, self._seq)
                ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
                if ok:
                    with self._truth_lock:
                        self._truth.append((self._seq, rendered_at, truth))
                    self.board.publish(EncodedFrame(self._seq, buf.tobytes(), rendered_at))
            next_t += period
            delay = next_t - time.monotonic()
            if delay < -period:  # fell behind (busy machine): do not try to catch up in a burst
                next_t = time.monotonic()
                delay = 0.0
            self._stop.wait(max(delay, 0.0))


def draw_stamp(img: Image, seq: int) -> None:
    """Write ``seq`` as STAMP_BITS blocks (white = 1) along the top edge, least bit first."""
    b = STAMP_BLOCK_PX
    for i in range(STAMP_BITS):
        img[0:b, i * b : (i + 1) * b] = 255 if (seq >> i) & 1 else 0


def read_stamp(img: np.ndarray) -> int:
    """The sequence number :func:`draw_stamp` wrote (grey or BGR image)."""
    grey = img if img.ndim == 2 else img[..., 1]
    b = STAMP_BLOCK_PX
    seq = 0
    for i in range(STAMP_BITS):
        block = grey[b // 4 : 3 * b // 4, i * b + b // 4 : i * b + 3 * b // 4]
        if float(block.mean()) > 127:
            seq |= 1 << i
    return seq
