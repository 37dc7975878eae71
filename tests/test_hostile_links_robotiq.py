"""The Robotiq drivers against their fakes through a hostile pty relay
(tests/doubles/hostile_link.py): the 2F over Modbus RTU and the FT 300's identify and frame
stream keep decoding one-byte, randomly cut and coalesced bytes; a dropped byte costs the 2F
one retry and the FT 300 one frame (it resyncs on header and CRC); sustained loss fails with
the driver's own errors (``RobotiqNoResponse``, a ``ConnectionError``; ``FTStaleData``, a
``TimeoutError``). Assertions are on events, counters and error types, not on wall-clock."""

from __future__ import annotations

import asyncio
import logging

import pytest
from doubles.hostile_link import Hostility, PtyRelay

from sdi_hw.config.robotiq import FT300Config, GripperLinkConfig
from sdi_hw.drivers.robotiq import errors as E
from sdi_hw.drivers.robotiq.ft300 import FT300, FTEvent
from sdi_hw.drivers.robotiq.gripper import Gripper
from sdi_hw.drivers.robotiq.gripper_codec import encode_command
from sdi_hw.fakes.robotiq.ft300_fake import FakeFT300
from sdi_hw.fakes.robotiq.gripper_fake import FakeGripper

WAIT_S = 10.0  # generous: the other core may be busy
#: A status read (FC04, 3 registers): 8 bytes up, 11 down.
READ_REQUEST_BYTES = 8
#: The FT 300's FC16 acknowledgement of the start request, skipped by the frame search.
START_ACK_BYTES = 8


@pytest.fixture(autouse=True)
def _quiet_pymodbus(caplog):
    caplog.set_level(logging.CRITICAL, logger="pymodbus")


def gripper_cfg(port: str, **kw) -> GripperLinkConfig:
    base = dict(
        port=port,
        timeout_s=0.2,
        retries=2,
        activation_timeout_s=5.0,
        move_timeout_s=6.0,
        reconnect_timeout_s=1.0,
    )
    return GripperLinkConfig(**(base | kw))


def ft_cfg(port: str, **kw) -> FT300Config:
    return FT300Config(port=port, **({"reconnect_timeout_s": 1.0, "stale_after_s": 0.5} | kw))


async def take(sub, n: int) -> list:
    async with asyncio.timeout(WAIT_S):
        return [await sub.get() for _ in range(n)]


# --- 2F over Modbus RTU -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("up", "down"),
    [
        (Hostility(max_piece=1), Hostility(max_piece=1)),
        (Hostility(max_piece=5, delay_s=0.002, seed=7), Hostility(max_piece=4, seed=8)),
    ],
    ids=["one-byte", "random-cuts"],
)
async def test_gripper_activates_and_moves_over_cut_bytes(up: Hostility, down: Hostility) -> None:
    # A 1 s reply timeout: a loaded host paces the pieces slowly, and what is tried here is
    # the framing of cut bytes, not the timeout (the tests below try that).
    async with FakeGripper(activation_s=0.2) as fake, PtyRelay(fake.port, up=up, down=down) as r:
        async with Gripper(gripper_cfg(r.path, timeout_s=1.0)) as g:
            st = await g.activate()
            assert st.activated
            result = await g.move(40.0, speed_mm_s=150.0, force_n=40.0)
            assert result.outcome == "reached"
            assert result.width_mm == pytest.approx(40.0, abs=1.0)
        assert fake.slave.requests > 10
    assert r.up.stats.writes > 20 and r.down.stats.writes > 20
    if up.max_piece == 1:
        assert r.down.stats.one_byte_writes == r.down.stats.writes


@pytest.mark.parametrize("direction", ["up", "down"])
async def test_gripper_asks_again_after_a_dropped_byte(direction: str) -> None:
    async with FakeGripper(activation_s=0.2) as fake, PtyRelay(fake.port) as r:
        async with Gripper(gripper_cfg(r.path)) as g:
            await g.read_status()
            requests = fake.slave.requests
            sent = r.up.stats.bytes_in
            getattr(r, direction).drop_next(1)  # one byte of the request, or of the reply
            st = await g.read_status()
            assert st is g.last_status
            assert getattr(r, direction).stats.drop_events == 1
            # The request went up twice: once lost (or unanswered), once answered.
            assert r.up.stats.bytes_in - sent == 2 * READ_REQUEST_BYTES
            assert fake.slave.requests - requests == (2 if direction == "down" else 1)


async def test_gripper_late_replies_never_pair_with_a_later_request() -> None:
    # Replies held 150 ms, past the 100 ms read timeout: each exchange times out, asks again,
    # and the late reply to the first try arrives with (or before) the second's. A stale
    # reply must never be taken for a later request's: after writing position p, the status
    # read echoes p, and every write's echo matches.
    async with FakeGripper(activation_s=0.2) as fake, PtyRelay(fake.port) as r:
        async with Gripper(gripper_cfg(r.path, timeout_s=0.1, retries=2)) as g:
            await g.activate()
            r.down.set(Hostility(coalesce_s=0.15))
            for p in (100, 120, 140):
                await g.write_command(encode_command(act=True, gto=True, position=p, force=50))
                assert (await g.read_status()).gPR == p
            assert r.down.stats.most_reads_joined >= 2


async def test_gripper_sustained_loss_is_no_response() -> None:
    async with FakeGripper(activation_s=0.2) as fake, PtyRelay(fake.port) as r:
        async with Gripper(gripper_cfg(r.path, timeout_s=0.1, retries=1)) as g:
            await g.read_status()
            r.down.blackhole()
            with pytest.raises(E.RobotiqNoResponse, match="did not answer") as info:
                await g.read_status()
            assert isinstance(info.value, ConnectionError)
            r.down.resume()
            async with asyncio.timeout(WAIT_S):  # the link is usable again: so is the driver
                while True:
                    try:
                        await g.read_status()
                        break
                    except E.RobotiqNoResponse:
                        continue


# --- FT 300 -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "down",
    [Hostility(max_piece=1), Hostility(max_piece=9, seed=4), Hostility(coalesce_s=0.05)],
    ids=["one-byte", "random-cuts", "coalesced"],
)
async def test_ft300_identifies_and_streams_over_cut_or_joined_bytes(down: Hostility) -> None:
    async with FakeFT300() as fake, PtyRelay(fake.port, down=down) as r:
        async with FT300(ft_cfg(r.path)) as s:
            assert s.identity is not None and s.identity.serial == "FTS-1234"
            await s.start_stream()
            with s.subscribe() as sub:
                samples = await take(sub, 40)
            seqs = [x.seq for x in samples]
            assert seqs == list(range(seqs[0], seqs[0] + 40))
            assert s.crc_errors == 0 and s.decoder.skipped_bytes == START_ACK_BYTES
    if down.coalesce_s:
        assert r.down.stats.most_reads_joined >= 3  # several frames in one write
    if down.max_piece == 1:
        assert r.down.stats.one_byte_writes == r.down.stats.writes


async def test_ft300_resyncs_after_dropped_bytes() -> None:
    async with FakeFT300() as fake, PtyRelay(fake.port, down=Hostility(max_piece=16)) as r:
        async with FT300(ft_cfg(r.path)) as s:
            await s.start_stream()
            with s.subscribe() as sub:
                await take(sub, 10)
                for n in (1, 3, 7):  # a byte, a few, most of a frame
                    assert s.latest is not None
                    last = s.latest.seq
                    r.down.drop_next(n)
                    async with asyncio.timeout(WAIT_S):  # the stream goes on past the drop
                        while (await sub.get()).seq < last + 20:
                            pass
            assert r.down.stats.dropped_bytes == 11
            assert s.decoder.skipped_bytes > START_ACK_BYTES  # it threw the torn frames away ...
            assert not s.stale  # ... and never went stale


async def test_ft300_sustained_loss_is_stale_data_then_fresh() -> None:
    async with FakeFT300() as fake, PtyRelay(fake.port) as r:
        async with FT300(ft_cfg(r.path, stale_after_s=0.2)) as s:
            events: list[FTEvent] = []
            fresh = asyncio.Event()

            def on_event(e: FTEvent) -> None:
                events.append(e)
                if e.kind == "fresh":
                    fresh.set()

            s.add_listener(on_event)
            await s.start_stream()
            with s.subscribe() as sub:
                await take(sub, 5)
                r.down.blackhole()
                with pytest.raises(E.FTStaleData) as info:
                    async with asyncio.timeout(WAIT_S):
                        while True:
                            await sub.get()
                assert isinstance(info.value, TimeoutError)
                assert s.stale
                r.down.resume()
                async with asyncio.timeout(WAIT_S):
                    await fresh.wait()
                assert len(await take(sub, 5)) == 5
            assert [e.kind for e in events][:2] == ["stale", "fresh"]


async def test_ft300_noise_on_the_line_is_skipped() -> None:
    # Random 1-in-20 pieces lost on a cut stream: frames are torn everywhere; every frame
    # that comes through whole is decoded, every torn one is thrown away by header and CRC.
    down = Hostility(max_piece=6, drop_prob=0.05, seed=99)
    async with FakeFT300() as fake, PtyRelay(fake.port) as r:
        async with FT300(ft_cfg(r.path)) as s:
            await s.start_stream()
            r.down.set(down)
            with s.subscribe() as sub:
                got = await take(sub, 30)
            assert all(abs(x.raw[2]) < 1e3 for x in got)  # no garbage decoded as a wrench
            assert r.down.stats.drop_events > 0 and s.decoder.skipped_bytes > START_ACK_BYTES


async def test_gripper_a_late_reply_is_not_taken_for_the_next_request() -> None:
    # Modbus RTU has no transaction id: pymodbus pairs whatever arrives with the request
    # outstanding. A status read that timed out (replies held in the relay) and then a
    # write: the held FC04 replies arrive while the FC16 is outstanding. Found by the soak on
    # a loaded host as "write echo 0/0 != 1000/3" (and, the other way round, as a status read
    # "returning 0 registers"). The driver must tell the stale reply by its function code,
    # let it go, and get the write's own echo.
    async with FakeGripper(activation_s=0.2) as fake, PtyRelay(fake.port) as r:
        async with Gripper(gripper_cfg(r.path, timeout_s=0.1, retries=1)) as g:
            await g.activate()
            r.down.stall()
            with pytest.raises(E.RobotiqNoResponse):
                await g.read_status()
            sent = r.up.stats.bytes_in
            cmd = encode_command(act=True, gto=True, position=120, force=50)
            writing = asyncio.create_task(g.write_command(cmd))
            async with asyncio.timeout(WAIT_S):
                await r.up.changes.until(lambda: r.up.stats.bytes_in > sent)  # the FC16 is up
            r.down.resume()  # two late FC04 replies, then the FC16's echo
            async with asyncio.timeout(WAIT_S):
                await writing
            assert g.stale_replies >= 1
            st = await g.read_status()
            assert st.gPR == 120
