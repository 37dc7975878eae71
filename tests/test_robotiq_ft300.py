"""FT 300 driver against the FT 300 fake on a pseudo-terminal."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from sdi_hw.config.robotiq import FT300Config
from sdi_hw.drivers.robotiq import errors as E
from sdi_hw.drivers.robotiq.ft300 import FT300, FTEvent
from sdi_hw.fakes.robotiq.ft300_fake import FakeFT300

WAIT_S = 5.0


#: Tests other than the watchdog's own use a slack stale limit, so a busy core cannot trip it.
SLACK_STALE_S = 0.5


def cfg(port: str, **kw) -> FT300Config:
    base = {"reconnect_timeout_s": 1.0, "stale_after_s": SLACK_STALE_S}
    return FT300Config(port=port, **(base | kw))


async def take(sub, n: int) -> list:
    async with asyncio.timeout(WAIT_S):
        return [await sub.get() for _ in range(n)]


@pytest.fixture
async def fake():
    async with FakeFT300() as f:
        yield f


@pytest.fixture
async def sensor(fake):
    async with FT300(cfg(fake.port)) as s:
        yield s


async def test_identify_and_stream_the_world_wrench(fake, sensor):
    assert sensor.identity is not None
    assert sensor.identity.serial == "FTS-1234"
    assert sensor.identity.firmware == "FTS-1.0.4"
    assert sensor.identity.production_year == 2019
    await sensor.start_stream()
    with sensor.subscribe() as sub:
        samples = await take(sub, 50)
    truth = np.asarray(fake.world.wrist_wrench()) + fake.bias
    mean = np.mean([s.raw for s in samples], axis=0)
    assert np.allclose(mean, truth, atol=[0.1, 0.1, 0.1, 0.004, 0.004, 0.004])
    assert np.std([s.raw[2] for s in samples]) > 0.02  # the fake's noise is there
    seqs = [s.seq for s in samples]
    assert seqs == sorted(seqs) and len(set(seqs)) == 50
    assert sensor.latest is not None and sensor.latest.seq >= seqs[-1]
    assert sensor.crc_errors == 0


async def test_sensor_left_streaming_is_stopped_at_connect():
    async with FakeFT300(boot_stream=True) as fake:
        assert fake.streaming
        async with FT300(cfg(fake.port)) as s:
            assert not fake.streaming
            assert s.identity is not None and s.identity.serial == "FTS-1234"


async def test_stream_stop_and_restart(fake, sensor):
    await sensor.start_stream()
    with sensor.subscribe() as sub:
        await take(sub, 5)
        await sensor.stop_stream()
        assert not fake.streaming and not sensor.streaming
        assert (await sensor.identify()).serial == "FTS-1234"  # Modbus works again
        await sensor.start_stream()
        assert len(await take(sub, 5)) == 5


async def test_crc_errors_are_counted_and_never_delivered(fake, sensor):
    sent: dict[int, np.ndarray] = {}
    fake.on_frame = lambda seq, w, t: sent.__setitem__(seq, np.round(w[:3] * 100) / 100)
    await sensor.start_stream()
    with sensor.subscribe() as sub:
        await take(sub, 3)
        fake.corrupt_frames = 5
        samples = await take(sub, 30)
    assert sensor.crc_errors >= 5
    valid = list(sent.values())
    for s in samples:
        assert any(np.allclose(s.raw[:3], v, atol=0.006) for v in valid)


async def test_dropped_bytes_resync(fake, sensor):
    await sensor.start_stream()
    with sensor.subscribe() as sub:
        await take(sub, 3)
        before = sensor.decoder.skipped_bytes
        fake.drop_bytes = 3
        assert len(await take(sub, 10)) == 10
    assert sensor.decoder.skipped_bytes > before


async def test_header_bytes_inside_payloads(fake, sensor):
    fake.tricky_every = 2
    await sensor.start_stream()
    with sensor.subscribe() as sub:
        samples = await take(sub, 20)
    fx = [s.raw[0] for s in samples]
    assert sum(1 for f in fx if f == 200.0) >= 9
    assert all(f == 200.0 or abs(f - fake.bias[0]) < 1.0 for f in fx)


async def test_stale_data_raises_in_every_subscriber_and_emits_events(fake):
    async with FT300(cfg(fake.port, stale_after_s=0.03)) as sensor:
        await _stale_case(fake, sensor)


async def _stale_case(fake, sensor):
    events: list[FTEvent] = []
    sensor.add_listener(events.append)
    await sensor.start_stream()
    a, b = sensor.subscribe(), sensor.subscribe()
    await take(a, 2)
    await take(b, 2)
    fake.stall(0.6)
    for sub in (a, b):
        with pytest.raises(E.FTStaleData):
            async with asyncio.timeout(WAIT_S):
                while True:
                    await sub.get()
    assert [e.kind for e in events] == ["stale"]
    assert sensor.stale
    # The stream resumes after the stall (a busy core may add a stale episode: tolerated here).
    async with asyncio.timeout(WAIT_S):
        while True:
            try:
                await a.get()
                break
            except E.FTStaleData:
                continue
    kinds = [e.kind for e in events]
    assert kinds[:2] == ["stale", "fresh"] and kinds[-1] == "fresh" and not sensor.stale
    a.close()
    b.close()


async def test_unplug_and_reconnect_on_the_same_path(tmp_path):
    link = tmp_path / "ttyFT300"
    events: list[str] = []
    async with FakeFT300(link=link) as fake:
        async with FT300(cfg(str(link))) as sensor:
            sensor.add_listener(lambda e: events.append(e.kind))
            await sensor.start_stream()
            with sensor.subscribe() as sub:
                await take(sub, 3)
                fake.unplug()
                with pytest.raises(E.FTLinkLost):
                    async with asyncio.timeout(WAIT_S):
                        while True:
                            await sub.get()
                assert not sensor.link_up and "link_lost" in events
                fake.replug(streaming=True)  # it comes back still streaming
                ident = await sensor.reconnect()
                assert ident.serial == "FTS-1234" and sensor.streaming
                assert len(await take(sub, 5)) == 5
            assert events[-1] == "reconnected"


async def test_auto_reconnect(tmp_path):
    link = tmp_path / "ttyFT300"
    async with FakeFT300(link=link) as fake:
        async with FT300(cfg(str(link), reconnect_timeout_s=0.2), auto_reconnect=True) as sensor:
            back = asyncio.Event()
            sensor.add_listener(lambda e: back.set() if e.kind == "reconnected" else None)
            await sensor.start_stream()
            with sensor.subscribe() as sub:
                await take(sub, 2)
                fake.unplug()
                asyncio.get_running_loop().call_later(0.5, fake.replug)  # longer than one try
                async with asyncio.timeout(WAIT_S):
                    await back.wait()
                assert sensor.streaming
                samples = []
                async with asyncio.timeout(WAIT_S):
                    while len(samples) < 3:
                        try:
                            samples.append(await sub.get())
                        except E.FTLinkLost:
                            continue


async def test_reconnect_gives_up_when_the_port_stays_away(tmp_path):
    link = tmp_path / "ttyFT300"
    async with FakeFT300(link=link) as fake:
        async with FT300(cfg(str(link), reconnect_timeout_s=0.3)) as sensor:
            fake.unplug()
            with pytest.raises(E.RobotiqLinkError):
                await sensor.reconnect()


async def test_tare(fake, sensor):
    await sensor.start_stream()
    bias = await sensor.tare(30)
    truth = np.asarray(fake.world.wrist_wrench()) + fake.bias
    assert np.allclose(bias, truth, atol=0.1)
    with sensor.subscribe() as sub:
        samples = await take(sub, 30)
    assert np.allclose(np.mean([s.wrench for s in samples], axis=0), 0.0, atol=0.1)


async def test_tare_needs_the_stream(sensor):
    with pytest.raises(E.FTNotStreaming):
        await sensor.tare(5)


async def test_no_answer_is_a_typed_error():
    async with FakeFT300(device_id=5) as fake:
        s = FT300(cfg(fake.port, modbus_timeout_s=0.05, modbus_retries=1))
        with pytest.raises(E.RobotiqNoResponse):
            await s.connect()
        await s.close()


async def test_stream_that_never_starts(fake, sensor):
    fake.stall(3.0)
    with pytest.raises(E.RobotiqTimeout):
        await sensor.start_stream()
    assert not sensor.streaming


async def test_missing_port():
    with pytest.raises(E.RobotiqLinkError):
        await FT300(cfg("/dev/does-not-exist-ft300")).connect()
