"""The executive's force code against the real FT 300 driver and its fake on a pty: the record
tap, the guard on real samples, and a stale stream during a motion faulting the step."""

from __future__ import annotations

import asyncio

import pytest
from doubles import ListSink, default_cell, devices_for, plan_for

from sdi_hw.config import load_scenario
from sdi_hw.config.robotiq import FT300Config
from sdi_hw.drivers.robotiq import errors as E
from sdi_hw.drivers.robotiq.ft300 import FT300
from sdi_hw.executive.guards import ForceGuard
from sdi_hw.executive.ports import Devices, ForceSensorPort
from sdi_hw.executive.procedure import Procedure
from sdi_hw.executive.telemetry import tap_wrench
from sdi_hw.fakes.robotiq.ft300_fake import FakeFT300

WAIT_S = 5.0


@pytest.fixture
async def sensor():
    async with FakeFT300() as fake:
        cfg = FT300Config(port=fake.port, reconnect_timeout_s=1.0, stale_after_s=0.1)
        async with FT300(cfg) as s:
            await s.start_stream()
            yield fake, s


class CountingSink(ListSink):
    def __init__(self, n: int) -> None:
        super().__init__()
        self.n = n
        self.enough = asyncio.Event()

    def write(self, topic, payload, log_time_ns=None):
        super().write(topic, payload, log_time_ns)
        if len(self.topic("/ft300/wrench")) >= self.n:
            self.enough.set()


async def test_the_driver_fits_the_port_and_the_tap_records_every_sample(sensor):
    _fake, ft = sensor
    assert isinstance(ft, ForceSensorPort)
    sink = CountingSink(50)
    tap = asyncio.create_task(tap_wrench(ft, sink))
    try:
        async with asyncio.timeout(WAIT_S):
            await sink.enough.wait()
    finally:
        tap.cancel()
        await asyncio.gather(tap, return_exceptions=True)
    rows = sink.topic("/ft300/wrench")
    assert all(set(r) == {"t_s", "fx", "fy", "fz", "tx", "ty", "tz"} for r in rows)
    t = [r["t_s"] for r in rows]
    assert t == sorted(t)


async def test_guard_on_real_samples_after_a_tare(sensor):
    _fake, ft = sensor
    await ft.tare()
    g = ForceGuard("quiet", threshold_n=5.0, direction=None, samples=3, hysteresis_n=0.5)
    with ft.subscribe() as sub:
        async with asyncio.timeout(WAIT_S):
            for _ in range(50):
                s = await sub.get()
                assert not g.update(s)
    assert g.max_seen_n < 1.0  # tared: only the fake's noise is left
    assert g.last is not None and g.last.t_host > 0


async def test_a_stale_stream_during_a_motion_faults_the_step(sensor):
    fake, ft = sensor
    sc = load_scenario("card")
    d = devices_for(default_cell(sc))
    proc = Procedure(
        Devices(arm=d.arm, gripper=d.gripper, ft=ft, vision=d.vision), sc, plan_for(sc)
    )
    motion = asyncio.Event()

    async def long_motion():
        motion.set()
        await asyncio.sleep(30)

    async def stall_when_moving():
        await motion.wait()
        fake.stall(0.6)

    staller = asyncio.create_task(stall_when_moving())
    try:
        with pytest.raises(E.FTStaleData):
            async with asyncio.timeout(WAIT_S):
                await proc.watched(long_motion())
    finally:
        await asyncio.gather(staller, return_exceptions=True)
