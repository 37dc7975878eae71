"""Capture: sources, newest-frame semantics, stall and reconnect — scripted and over HTTP."""

from __future__ import annotations

import asyncio
import queue

import cv2
import numpy as np
import pytest
from test_camera_helpers import WAIT_S, camera_config, start_fake

from sdi_hw.config.camera import CameraConfig
from sdi_hw.drivers.camera.camera import Camera
from sdi_hw.drivers.camera.capture import FrameGrabber, _configure_v4l2, parse_source
from sdi_hw.drivers.camera.errors import CameraOpenError, CameraSourceError, CameraStalled
from sdi_hw.fakes.webcam.fake import read_stamp

# --- sources ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("source", "arg"),
    [("0", 0), ("/dev/video2", "/dev/video2"), ("http://127.0.0.1:8/s.mjpg", None)],
)
def test_sources_are_recognised(source, arg) -> None:
    got, _ = parse_source(source)
    assert got == (arg if arg is not None else source)


@pytest.mark.parametrize("source", ["ftp://host/x", "camera", "", "video0"])
def test_unknown_sources_are_refused_at_construction(source) -> None:
    with pytest.raises(CameraSourceError, match="expected /dev/videoN"):
        Camera(CameraConfig(source=source))


async def test_missing_device_is_a_stall_with_the_open_error() -> None:
    cfg = CameraConfig(source="/dev/video-does-not-exist", reconnect_min_s=0.05)
    async with Camera(cfg) as cam:
        with pytest.raises(CameraStalled, match="cannot open camera source"):
            await cam.next_frame(0, timeout_s=1.0)
        assert cam.stats.open_failures >= 1 and cam.stats.frames == 0


# --- newest-frame semantics with a scripted capture ---------------------------------------


class ScriptedCapture:
    """Stands in for cv2.VideoCapture: read() returns what the test queues (None = fail)."""

    def __init__(self, q: queue.Queue) -> None:
        self.q = q
        self.released = False

    def read(self):
        item = self.q.get(timeout=WAIT_S)
        return (False, None) if item is None else (True, item)

    def release(self) -> None:
        self.released = True

    def getBackendName(self) -> str:
        return "SCRIPTED"


def _image(value: int) -> np.ndarray:
    return np.full((32, 32, 3), value, np.uint8)


def test_only_the_newest_frame_is_kept() -> None:
    q: queue.Queue = queue.Queue()
    caps: list[ScriptedCapture] = []

    def opener(cfg, source):
        caps.append(ScriptedCapture(q))
        return caps[-1]

    g = FrameGrabber(CameraConfig(), "0", opener=opener)
    g.start()
    try:
        for v in range(1, 6):
            q.put(_image(v))
        newest = g.wait_newer(4, WAIT_S)
        assert newest is not None and newest.seq == 5 and newest.image[0, 0, 0] == 5
        # A slow consumer that saw frame 1 gets frame 5 next, never the stale 2, 3, 4 …
        assert g.wait_newer(1, WAIT_S).seq == 5
        # … and nothing new until the camera sends something.
        assert g.wait_newer(5, 0.05) is None
    finally:
        q.put(None)
        g.stop()
    assert caps[0].released


def test_a_failed_read_reopens_the_capture() -> None:
    q: queue.Queue = queue.Queue()
    caps: list[ScriptedCapture] = []

    def opener(cfg, source):
        caps.append(ScriptedCapture(q))
        return caps[-1]

    g = FrameGrabber(CameraConfig(reconnect_min_s=0.01), "0", opener=opener)
    g.start()
    try:
        q.put(_image(1))
        assert g.wait_newer(0, WAIT_S) is not None
        q.put(None)  # read fails: a stall
        q.put(_image(2))
        f = g.wait_newer(1, WAIT_S)
        assert f is not None and f.image[0, 0, 0] == 2
        assert g.stats.stalls == 1 and g.stats.opens == 2 and caps[0].released
    finally:
        q.put(None)
        g.stop()


def test_open_failures_back_off_and_retry() -> None:
    q: queue.Queue = queue.Queue()
    attempts = []

    def opener(cfg, source):
        attempts.append(1)
        if len(attempts) < 3:
            raise CameraOpenError("device busy")
        return ScriptedCapture(q)

    g = FrameGrabber(CameraConfig(reconnect_min_s=0.01), "0", opener=opener)
    g.start()
    try:
        q.put(_image(7))
        f = g.wait_newer(0, WAIT_S)
        assert f is not None and g.stats.open_failures == 2 and g.stats.last_error == "device busy"
    finally:
        q.put(None)
        g.stop()


# --- over HTTP from the fake --------------------------------------------------------------


async def test_capture_1080p_from_the_fake_url() -> None:
    fake = start_fake()
    try:
        async with Camera(camera_config(fake.url)) as cam:
            f1 = await cam.next_frame(0)
            f2 = await cam.next_frame(f1.seq)
            assert f1.size == (1920, 1080) and f1.image.dtype == np.uint8
            assert f2.seq > f1.seq and f2.stamp > f1.stamp
            assert cam.backend == "FFMPEG"
    finally:
        fake.stop()


async def test_a_stopped_camera_costs_nothing_and_restarts_with_newer_frames() -> None:
    fake = start_fake()
    try:
        cam = Camera(camera_config(fake.url))
        await cam.start()
        f1 = await cam.next_frame(0)
        await cam.stop()
        assert not cam.streaming
        # nobody watches: the fake renders nothing (as a UVC camera with no client streams
        # nothing)
        assert await asyncio.to_thread(_wait, lambda: fake.server.clients == 0)
        rendered = fake.truth()[0]
        assert fake.board.wait_newer(rendered, 0.5) is None
        await cam.start()
        assert cam.streaming and cam.latest() is None  # no stale frame from before the stop
        f2 = await cam.next_frame(0)
        assert f2.seq > f1.seq and fake.truth()[0] > rendered
        await cam.stop()
    finally:
        fake.stop()


def _wait(predicate, timeout_s: float = WAIT_S) -> bool:
    import time

    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


async def test_slow_consumer_gets_the_newest_frame_over_http() -> None:
    fake = start_fake(stamp_frames=True)
    try:
        async with Camera(camera_config(fake.url)) as cam:
            f1 = await cam.next_frame(0)
            s1 = read_stamp(f1.image)
            # The consumer is busy while the fake sends 8 more frames …
            await asyncio.to_thread(fake.board.wait_newer, s1 + 7, WAIT_S)
            assert await cam.wait_for(lambda: read_stamp(cam.latest().image) >= s1 + 2, WAIT_S)
            f2 = await cam.next_frame(f1.seq)
            # … then it gets a recent frame, not the one right after f1 from a queue.
            assert read_stamp(f2.image) >= s1 + 2
    finally:
        fake.stop()


async def test_stall_is_detected_and_the_stream_reopened() -> None:
    fake = start_fake()
    try:
        async with Camera(camera_config(fake.url, stall_timeout_s=0.5)) as cam:
            f1 = await cam.next_frame(0)
            fake.faults.stall(True)
            assert await cam.wait_for(lambda: cam.stats.stalls >= 1, WAIT_S)
            last = cam.latest().seq
            with pytest.raises(CameraStalled, match="no new frame"):
                await cam.next_frame(last, timeout_s=0.3)
            fake.faults.stall(False)
            f2 = await cam.next_frame(last)
            assert f2.seq > f1.seq and cam.stats.opens >= 2
    finally:
        fake.stop()


async def test_dropped_connection_is_reopened() -> None:
    fake = start_fake()
    try:
        async with Camera(camera_config(fake.url)) as cam:
            f1 = await cam.next_frame(0)
            fake.faults.drop_clients()
            assert await cam.wait_for(lambda: cam.stats.opens >= 2, WAIT_S)
            f2 = await cam.next_frame(f1.seq)
            assert f2.seq > f1.seq and cam.stats.stalls >= 1
    finally:
        fake.stop()


async def test_nothing_listening_is_a_stall_with_the_reason() -> None:
    fake = start_fake()
    url = fake.url
    fake.stop()  # the port is now closed
    async with Camera(camera_config(url)) as cam:
        with pytest.raises(CameraStalled, match="cannot open"):
            await cam.next_frame(0, timeout_s=1.5)


class PropertyRecorder:
    """A V4L2 capture's property interface: records set() calls, refuses some."""

    def __init__(self, refuse: set[int], size: tuple[int, int]) -> None:
        self.calls: list[tuple[int, float]] = []
        self.refuse = refuse
        self.size = size

    def set(self, prop: int, value: float) -> bool:
        self.calls.append((prop, value))
        return prop not in self.refuse

    def get(self, prop: int) -> float:
        return {cv2.CAP_PROP_FRAME_WIDTH: self.size[0], cv2.CAP_PROP_FRAME_HEIGHT: self.size[1]}[
            prop
        ]


def test_v4l2_settings_fourcc_first_and_refusals_reported(caplog) -> None:
    cfg = CameraConfig(exposure=150.0, focus=30.0)
    cap = PropertyRecorder(refuse={cv2.CAP_PROP_FOCUS}, size=(1280, 720))
    refused = _configure_v4l2(cap, cfg, "/dev/video0")
    props = [p for p, _ in cap.calls]
    assert props[0] == cv2.CAP_PROP_FOURCC  # before size and rate, or MJPG 1080p is refused
    assert cap.calls[0][1] == cv2.VideoWriter.fourcc(*"MJPG")
    assert (cv2.CAP_PROP_BUFFERSIZE, 1) in cap.calls and (cv2.CAP_PROP_AUTOFOCUS, 0) in cap.calls
    assert (cv2.CAP_PROP_AUTO_EXPOSURE, 1) in cap.calls  # V4L2 manual
    assert (cv2.CAP_PROP_EXPOSURE, 150.0) in cap.calls
    assert refused == ["focus", "size (device gives 1280×720)"]
    assert "refused: focus" in caplog.text
