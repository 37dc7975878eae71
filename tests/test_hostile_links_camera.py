"""The camera driver against the webcam fake's MJPEG stream through a hostile TCP relay
(tests/doubles/hostile_link.py): frames cut at random and joined keep decoding; a stalled
link is ``CameraStalled`` (a ``TimeoutError``) and the stream comes back when the link does;
a reset is reopened. Assertions are on frames, counters and error types."""

from __future__ import annotations

from urllib.parse import urlsplit

import pytest
from doubles.hostile_link import Hostility, TcpRelay
from test_camera_helpers import WAIT_S, camera_config, start_fake

from sdi_hw.drivers.camera.camera import Camera
from sdi_hw.drivers.camera.errors import CameraStalled


def through(url: str, relay: TcpRelay) -> str:
    parts = urlsplit(url)
    return parts._replace(netloc=f"127.0.0.1:{relay.port}").geturl()


async def test_cut_and_joined_mjpeg_frames_decode() -> None:
    fake = start_fake(fps=5.0)
    port = urlsplit(fake.url).port
    assert port is not None
    down = Hostility(max_piece=4096, coalesce_s=0.03, seed=31)
    try:
        async with TcpRelay("127.0.0.1", port, up=Hostility(max_piece=1), down=down) as r:
            async with Camera(camera_config(through(fake.url, r))) as cam:
                f1 = await cam.next_frame(0)
                f2 = await cam.next_frame(f1.seq)
                f3 = await cam.next_frame(f2.seq)
                assert f1.size == (1920, 1080) and f3.seq > f2.seq > f1.seq
                assert cam.stats.stalls == 0
            assert r.down.stats.writes > 3 * 10  # every frame in many pieces
            assert r.up.stats.one_byte_writes == r.up.stats.writes  # the request byte by byte
    finally:
        fake.stop()


async def test_stalled_link_is_camera_stalled_then_streams_again() -> None:
    fake = start_fake(fps=5.0)
    port = urlsplit(fake.url).port
    assert port is not None
    try:
        async with TcpRelay("127.0.0.1", port) as r:
            cfg = camera_config(through(fake.url, r), stall_timeout_s=0.5)
            async with Camera(cfg) as cam:
                f1 = await cam.next_frame(0)
                r.down.stall()
                assert await cam.wait_for(lambda: cam.stats.stalls >= 1, WAIT_S)
                with pytest.raises(CameraStalled) as info:
                    await cam.next_frame(cam.latest().seq, timeout_s=0.3)
                assert isinstance(info.value, TimeoutError)
                r.down.resume()  # the link is back: so are the frames (reopened or not)
                f2 = await cam.next_frame(f1.seq, timeout_s=WAIT_S)
                assert f2.seq > f1.seq and cam.stats.stalls >= 1
    finally:
        fake.stop()


async def test_reset_link_is_reopened() -> None:
    fake = start_fake(fps=5.0)
    port = urlsplit(fake.url).port
    assert port is not None
    try:
        async with TcpRelay("127.0.0.1", port) as r:
            async with Camera(camera_config(through(fake.url, r))) as cam:
                f1 = await cam.next_frame(0)
                r.reset()
                assert await cam.wait_for(lambda: cam.stats.opens >= 2, WAIT_S)
                f2 = await cam.next_frame(f1.seq, timeout_s=WAIT_S)
                assert f2.seq > f1.seq and r.accepted >= 2
    finally:
        fake.stop()
