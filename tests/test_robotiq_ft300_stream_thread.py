"""The FT 300 fake keeps its 100 Hz stream while the simulated cell's event loop is blocked
(the stream runs on its own thread, as the sensor runs on its own MCU): on a loaded host the
cell's loop stalled 0.3 s and the driver's 250 ms stale watchdog tripped (lid trial #5)."""

from __future__ import annotations

import os
import time

from sdi_hw.fakes.robotiq.ft300_fake import PERIOD_S, FakeFT300

BLOCK_S = 0.3
FRAME_BYTES = 16


async def test_frames_keep_coming_while_the_event_loop_is_blocked():
    async with FakeFT300(boot_stream=True) as fake:
        fd = os.open(fake.port, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY)
        try:
            sent0 = fake.frames_sent
            time.sleep(BLOCK_S)  # noqa: ASYNC251 -- deliberately block the loop (the stall)
            sent = fake.frames_sent - sent0
            data = b""
            while True:
                try:
                    chunk = os.read(fd, 4096)
                except BlockingIOError:
                    break
                if not chunk:
                    break
                data += chunk
        finally:
            os.close(fd)
    expected = BLOCK_S / PERIOD_S  # 30 frames
    assert sent >= expected / 2, sent  # a busy core may delay a few; an asyncio task sent 0
    assert data.count(b"\x20\x4e") >= sent // 2 and len(data) >= FRAME_BYTES * (sent // 2)
