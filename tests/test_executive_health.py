"""The health watcher (``sdi_hw.executive.health``) against the real drivers and their fakes over
the wire: each fake's fault hook (FT 300 stall / unplug, 2F no reply / unplug, UR RTDE stall /
drop, webcam stall, the part slipping) is named by its monitor; raised while the executive is
in a state that does not use the device, it faults the run in that state, with the arm
stopped and the record readable.

The executive here drives the in-process doubles (``tests/doubles``), so every fault can only
come from the watcher; ``test_executive_health_sim.py`` runs the same on the simulated cell.
Timing figures (fault applied → fault raised) are ``bench/health.py``'s; these tests assert
the named fault, the state and the order of events.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Awaitable, Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from doubles import ListSink, default_cell, devices_for, plan_for
from test_camera_helpers import camera_config, start_fake

from sdi_hw.config import load_scenario
from sdi_hw.config.robotiq import FT300Config, GripperLinkConfig
from sdi_hw.drivers.camera.camera import Camera
from sdi_hw.drivers.camera.errors import CameraStalled
from sdi_hw.drivers.robotiq.errors import FTStreamLost, RobotiqNoResponse
from sdi_hw.drivers.robotiq.ft300 import FT300
from sdi_hw.drivers.robotiq.gripper import Gripper
from sdi_hw.drivers.ur.errors import LinkLost
from sdi_hw.drivers.ur.rtde.client import RTDEClient
from sdi_hw.executive.errors import PartLost
from sdi_hw.executive.health import (
    SHARED_HOST,
    CameraMonitor,
    FTMonitor,
    GripperMonitor,
    HealthWatcher,
    PartMonitor,
    RTDEMonitor,
)
from sdi_hw.executive.machine import Executive
from sdi_hw.executive.ports import DeviceMonitor, Devices, RunView
from sdi_hw.executive.telemetry import TeeSink
from sdi_hw.fakes.robotiq.ft300_fake import FakeFT300
from sdi_hw.fakes.robotiq.gripper_fake import FakeGripper
from sdi_hw.fakes.ur.controller import FakeURController
from sdi_hw.fakes.world.kinematic import KinematicWorld
from sdi_hw.record import RunRecorder, read_record

#: Generous: the other core may be busy.
WAIT_S = 10.0
RUNNING = RunView(state="approach")
#: The doubles' run at speeds that take it through in about a second.
FAST = {
    "speeds": {
        "travel_mm_s": 500,
        "approach_mm_s": 250,
        "search_mm_s": 50,
        "tilt_deg_s": 90,
        "regrasp_deg_s": 90,
        "tuck_deg_s": 90,
    }
}

pytestmark = pytest.mark.timeout(60)


async def until(cond: Callable[[], Any], timeout_s: float = WAIT_S) -> Any:
    """Until ``cond()`` returns something truthy (looked at every 10 ms); that value."""
    async with asyncio.timeout(timeout_s):
        while not (v := cond()):  # noqa: ASYNC110 - a check is a function of the clock
            await asyncio.sleep(0.01)
        return v


async def fault_of(monitors: list[Any], view: RunView = RUNNING) -> tuple[str, Exception]:
    """The first fault a watcher over ``monitors`` raises (their polls running)."""
    got: asyncio.Future[tuple[str, Exception]] = asyncio.get_running_loop().create_future()

    async def on_fault(device: str, err: Exception) -> None:
        if not got.done():
            got.set_result((device, err))

    task = asyncio.create_task(HealthWatcher(monitors, lambda: view, on_fault).run())
    try:
        async with asyncio.timeout(WAIT_S):
            return await got
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)


# --- the devices over the wire ----------------------------------------------------------------


@pytest.fixture
async def ft() -> AsyncIterator[tuple[FakeFT300, FT300]]:
    async with FakeFT300() as fake:
        cfg = FT300Config(port=fake.port, reconnect_timeout_s=1.0, stale_after_s=0.05)
        async with FT300(cfg) as s:
            await s.start_stream()
            yield fake, s


def holding_world() -> KinematicWorld:
    """A kinematic world whose fingertips stand in the middle of the part in its holder."""
    w = KinematicWorld()
    p = w.p
    flange = w.flange_pose()
    flange[:3, 3] = (p.part_home[0], p.part_home[1], p.fingertip_in_flange[2] + 0.04)
    w.set_flange_pose(flange)
    return w


@pytest.fixture
async def gripper() -> AsyncIterator[tuple[FakeGripper, Gripper]]:
    async with FakeGripper(holding_world(), activation_s=0.05) as fake:
        cfg = GripperLinkConfig(
            port=fake.port, timeout_s=0.1, retries=1, activation_timeout_s=3.0,
            move_timeout_s=4.0, reconnect_timeout_s=1.0,
        )  # fmt: skip
        async with Gripper(cfg) as g:
            await g.activate()
            yield fake, g


@pytest.fixture
async def rtde() -> AsyncIterator[tuple[FakeURController, RTDEClient]]:
    ctrl = FakeURController(KinematicWorld())
    ports = await ctrl.start()
    client = RTDEClient("127.0.0.1", ports["rtde"], outputs=["timestamp"], inputs={})
    try:
        await client.connect()
        yield ctrl, client
    finally:
        await client.close()
        await ctrl.stop()


@pytest.fixture
async def camera() -> AsyncIterator[tuple[Any, Camera]]:
    fake = start_fake("hole", fps=15.0)
    cam = Camera(camera_config(fake.url))
    try:
        yield fake, cam
    finally:
        await cam.stop()
        fake.stop()


@contextlib.asynccontextmanager
async def polling(m: DeviceMonitor) -> AsyncIterator[None]:
    task = asyncio.create_task(m.keep_alive())
    try:
        yield
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)


# --- each monitor names its device's fault -----------------------------------------------------


async def test_ft_monitor_names_a_silent_stream_then_a_lost_port(ft) -> None:
    fake, sensor = ft
    m = FTMonitor(sensor, silent_s=0.1)
    now = asyncio.get_running_loop().time
    await until(lambda: m.check(now(), RUNNING) is None)
    fake.stall(1.0)
    device, err = await fault_of([m])
    assert device == "FT 300"
    assert isinstance(err, FTStreamLost) and isinstance(err, ConnectionError)
    assert str(err).startswith("FT 300 stream lost: no frame for ")
    await until(lambda: m.check(now(), RUNNING) is None)  # frames again
    fake.unplug()
    _, err = await fault_of([m])
    assert isinstance(err, FTStreamLost) and str(err).startswith("FT 300 stream lost: ")


async def test_rtde_monitor_names_a_quiet_stream_and_a_drop(rtde) -> None:
    ctrl, client = rtde
    m = RTDEMonitor(client)
    assert client.frequency_hz == 500 and m.silent_s == 0.05  # e-Series: 50 ms
    await until(lambda: m.check(asyncio.get_running_loop().time(), RUNNING) is None)
    for fault in (lambda: ctrl.faults.stall("rtde", 1.0), lambda: ctrl.faults.drop("rtde")):
        await until(lambda: m.check(asyncio.get_running_loop().time(), RUNNING) is None)
        fault()
        device, err = await fault_of([m])
        assert device == "UR RTDE"
        assert isinstance(err, LinkLost) and str(err).startswith("RTDE stream lost: ")
    assert RTDEMonitor(type("CB3", (), {"frequency_hz": 125.0})()).silent_s == 0.1


async def test_gripper_monitor_polls_an_idle_2f_and_names_one_that_stops_answering(
    gripper,
) -> None:
    fake, g = gripper
    m = GripperMonitor(g, silent_s=0.3, poll_s=0.02)
    async with polling(m):
        await until(lambda: m.polls >= 3)  # idle: the monitor reads the status itself
        assert m.check(asyncio.get_running_loop().time(), RUNNING) is None
    fake.stalled = True
    device, err = await fault_of([m])
    assert device == "2F"
    assert isinstance(err, RobotiqNoResponse) and isinstance(err, ConnectionError)
    assert str(err).startswith("2F not answering: no status reply for ")
    fake.stalled = False
    await g.read_status()
    fake.unplug()
    _, err = await fault_of([m])
    assert str(err).startswith("2F not answering")


async def test_camera_monitor_watches_only_while_the_camera_streams(camera) -> None:
    fake, cam = camera
    m = CameraMonitor(cam, stalled_s=1.0, open_s=2.0)
    now = asyncio.get_running_loop().time
    assert m.check(now(), RUNNING) is None  # not in use
    await cam.start()
    await cam.next_frame()
    assert m.check(now(), RUNNING) is None
    fake.faults.stall(True)
    device, err = await fault_of([m])
    assert device == "camera"
    assert isinstance(err, CameraStalled) and isinstance(err, TimeoutError)
    assert str(err).startswith("camera stalled: no frame for ")
    await cam.stop()
    assert m.check(now(), RUNNING) is None


async def test_part_monitor_from_the_object_status_and_the_finger_position(gripper) -> None:
    fake, g = gripper
    out = await g.move(0.0, 150.0, 40.0)
    assert out.object_detected and out.width_mm == pytest.approx(5.0, abs=0.5)
    m = PartMonitor(g)
    t0 = asyncio.get_running_loop().time()
    held = RunView("approach", holding=True, grip_still=True, held_at=t0, part_min_width_mm=2.5)
    await g.read_status()
    assert m.check(t0, held) is None
    assert m.check(t0, RunView("approach", holding=False)) is None
    fake.slip_part()
    await g.read_status()
    err = m.check(t0, held)
    assert isinstance(err, PartLost) and str(err).startswith("part lost: ")
    assert "closed to 0.0 mm" in str(err)
    # The object status alone, fingers not through the part: only while they hold still.
    moving = RunView("regrasp", holding=True, grip_still=False, held_at=t0, part_min_width_mm=0)
    assert m.check(t0, moving) is None
    err = m.check(t0, RunView("approach", True, True, t0, 0.0))
    assert isinstance(err, PartLost) and "reports no object (at position)" in str(err)


async def test_the_watcher_confirms_a_violation_and_acts_once_per_episode() -> None:
    class Flaky:
        device = "flaky"

        def __init__(self) -> None:
            self.bad = 0

        def check(self, now: float, run: RunView) -> Exception | None:
            self.bad -= 1
            return RuntimeError("bad") if self.bad >= 0 else None

        async def keep_alive(self) -> None:
            return None

    flaky = Flaky()
    got: list[str] = []
    done = asyncio.Event()

    async def on_fault(device: str, err: Exception) -> None:
        got.append(f"{device}: {err}")
        done.set()

    w = HealthWatcher([flaky], lambda: RUNNING, on_fault)
    task = asyncio.create_task(w.run())
    try:
        flaky.bad = 1  # one bad look, then well again: not confirmed
        await until(lambda: flaky.bad < -3)
        assert got == []
        flaky.bad = 10**6
        async with asyncio.timeout(WAIT_S):
            await done.wait()
        await until(lambda: flaky.bad < 10**6 - 20)  # still bad, looked at again and again
        assert got == ["flaky: bad"] and [f.device for f in w.faults] == ["flaky"]
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)


# --- through the executive: the fault in the state it happens in -------------------------------


async def run_until_fault(
    tmp_path: Path,
    state: str,
    monitors: tuple[DeviceMonitor, ...],
    fault: Callable[[], Awaitable[None] | None],
) -> tuple[Any, Any, Any]:
    """A card run on the doubles, blocked inside ``state``; ``fault()`` there; the summary, the
    doubles' cell and the record."""
    sc = load_scenario("card", FAST)
    cell = default_cell(sc)
    cell.block_from = state
    path = tmp_path / "run.mcap"
    with RunRecorder(path) as rec:
        d = devices_for(cell)
        devices = Devices(d.arm, d.gripper, d.ft, d.vision, health=monitors)
        ex = Executive(devices, sc, plan_for(sc), sink=TeeSink(rec, ListSink(cell)))
        task = asyncio.create_task(ex.run())
        try:
            async with asyncio.timeout(WAIT_S * 3):
                await cell.blocked.wait()
                n_before = len(cell.calls)
                r = fault()
                if r is not None:
                    await r
                summary = await task
        finally:
            await ex.close()
    cell.calls = cell.calls[n_before:]
    return summary, cell, read_record(path)


def assert_faulted_in(summary: Any, cell: Any, rec: Any, state: str, kind: type, name: str) -> None:
    assert summary.state == "fault" and summary.stopped_in == state, summary
    f = summary.fault
    assert f["kind"] == kind.__name__ and f["error"].startswith(name), f
    assert f["state"] == state and "device" in f["readings"]
    # The arm stopped first, then the gripper held; nothing opened the fingers.
    cmds = [(dv, c) for dv, c, _ in cell.calls]
    assert cmds[0] == ("arm", "stop") and ("gripper", "stop") in cmds, cmds
    assert ("gripper", "move") not in cmds
    # The record is complete and tells it in order: the state, the fault, the stop.
    assert rec.complete
    moves = [(m["from"], m["to"]) for m in rec.topic("/executive/state")]
    assert moves[-1] == (state, "fault")
    logs = rec.topic("/log")
    t_log = rec.times_s("/log")
    i = next(k for k, m in enumerate(logs) if m["message"].startswith(f"fault in {state}"))
    assert name in logs[i]["message"]
    stops = [t for m, t in zip(rec.topic("/commands"), rec.times_s("/commands"), strict=True)
             if (m["device"], m["command"]) == ("arm", "stop")]  # fmt: skip
    assert stops and stops[-1] >= t_log[i]


async def test_ft_unplugged_in_approach_faults_there(tmp_path: Path, ft) -> None:
    fake, sensor = ft
    mons = (FTMonitor(sensor, 0.1),)
    s, cell, rec = await run_until_fault(tmp_path, "approach", mons, fake.unplug)
    assert_faulted_in(s, cell, rec, "approach", FTStreamLost, "FT 300 stream lost")
    assert s.fault["readings"]["device"] == "FT 300"


async def test_ft_stalled_in_locate_hole_faults_there(tmp_path: Path, ft) -> None:
    fake, sensor = ft
    s, cell, rec = await run_until_fault(
        tmp_path, "locate_hole", (FTMonitor(sensor, 0.1),), lambda: fake.stall(2.0)
    )
    assert_faulted_in(s, cell, rec, "locate_hole", FTStreamLost, "FT 300 stream lost: no frame")


async def test_2f_silent_in_tilt_faults_there(tmp_path: Path, gripper) -> None:
    fake, g = gripper
    mons = (GripperMonitor(g, 0.3, 0.02),)

    def stall() -> None:
        fake.stalled = True

    s, cell, rec = await run_until_fault(tmp_path, "tilt", mons, stall)
    assert_faulted_in(s, cell, rec, "tilt", RobotiqNoResponse, "2F not answering")


async def test_2f_unplugged_in_contact_g_faults_there(tmp_path: Path, gripper) -> None:
    fake, g = gripper
    mons = (GripperMonitor(g, 0.3, 0.02),)
    s, cell, rec = await run_until_fault(tmp_path, "contact_g", mons, fake.unplug)
    assert_faulted_in(s, cell, rec, "contact_g", RobotiqNoResponse, "2F not answering")


@pytest.mark.parametrize("hook", ["stall", "drop"])
async def test_rtde_quiet_in_locate_hole_faults_there(tmp_path: Path, rtde, hook: str) -> None:
    ctrl, client = rtde

    def fault() -> None:
        if hook == "stall":
            ctrl.faults.stall("rtde", 2.0)
        else:
            ctrl.faults.drop("rtde")

    s, cell, rec = await run_until_fault(tmp_path, "locate_hole", (RTDEMonitor(client),), fault)
    assert_faulted_in(s, cell, rec, "locate_hole", LinkLost, "RTDE stream lost")


async def test_camera_stalled_during_a_look_faults_there(tmp_path: Path, camera) -> None:
    fake, cam = camera
    mons = (CameraMonitor(cam, 1.0, 2.0),)

    async def look_then_stall() -> None:
        await cam.start()  # the look's camera (the doubles' vision is blocked in the look)
        await cam.next_frame()
        fake.faults.stall(True)

    s, cell, rec = await run_until_fault(tmp_path, "locate_part", mons, look_then_stall)
    assert_faulted_in(s, cell, rec, "locate_part", CameraStalled, "camera stalled")


async def test_part_slipping_in_approach_faults_part_lost_there(tmp_path: Path, gripper) -> None:
    fake, g = gripper
    out = await g.move(0.0, 150.0, 40.0)  # the real fingers hold the world's part
    assert out.object_detected
    mons = (GripperMonitor(g, 0.3, 0.02), PartMonitor(g))
    s, cell, rec = await run_until_fault(tmp_path, "approach", mons, fake.slip_part)
    assert_faulted_in(s, cell, rec, "approach", PartLost, "part lost")
    assert s.fault["readings"]["device"] == "part"


async def test_a_healthy_cell_runs_through(gripper, ft) -> None:
    """With every monitor of a healthy 2F and FT 300 watching, the doubles' run succeeds: the
    watcher does not fault a normal run (the part is held from the grasp to the release)."""
    _f, g = gripper
    _fft, sensor = ft
    await g.move(0.0, 150.0, 40.0)
    sc = load_scenario("card", FAST)
    cell = default_cell(sc)
    d = devices_for(cell)
    # The shared host's limits: this process may be starved of CPU in CI (the simulated cell's
    # figures); what is asserted is that a held part is never taken for a lost one.
    lim = SHARED_HOST
    mons = (
        FTMonitor(sensor, lim.ft_silent_s),
        GripperMonitor(g, lim.gripper_silent_s, lim.gripper_poll_s),
        PartMonitor(g),
    )
    devices = Devices(d.arm, d.gripper, d.ft, d.vision, health=mons)
    ex = Executive(devices, sc, plan_for(sc), sink=ListSink(cell))
    try:
        async with asyncio.timeout(60):
            summary = await ex.run()
    finally:
        await ex.close()
    assert summary.success, summary.fault
    assert ex.health is not None and ex.health.faults == []
    assert np.isfinite(summary.elapsed_s)
