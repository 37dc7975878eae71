"""Figures of the executive's health watcher (``sdi_hw.executive.health``).

Sections (merged into ``bench/results/health.json``; ``--only NAME`` runs one):

- ``devices``: detection latency, fault applied → the watcher's fault raised, per device and
  fault hook, the real drivers against their fakes over the wire in this process (FT 300 stall
  and unplug, 2F no reply and unplug, UR RTDE stall and drop, webcam stall, the part slipping
  out of the 2F's fingers in a kinematic world), ``-n`` times each, with the real cell's limits
  (``HealthLimits()``: FT 100 ms, RTDE 50 ms at 500 Hz, 2F 300 ms, camera 1 s). Goal: the limit
  plus one watcher tick (10 ms) and the confirmation (5 ms); part loss ≤ 100 ms.
- ``sim``: ``sdi run --faults`` on the simulated cell (its ``SHARED_HOST`` limits): the FT 300
  unplugged 4 s after the grasp and the part slipping 12 s after it; the state the run was in
  when the fault fired and where it faulted, the detection latency (the fault fired, as the
  simulated cell reports it in ``faults_fired`` → the fault state entered; for the slip this
  includes the part's fall out of the pads) and fault → the fake controller's ``decel_start``
  (goal ≤ 50 ms; none when the arm stood still at the fault).

Run: ``.venv/bin/python bench/health.py [-n N] [--only devices|sim]``.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import statistics
import sys
import tempfile
import time
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench._machine import machine
from sdi_hw.cli.insertion import insert_once
from sdi_hw.config import load_scenario
from sdi_hw.config.camera import CameraConfig, TagLayout
from sdi_hw.config.robotiq import FT300Config, GripperLinkConfig
from sdi_hw.drivers.camera.camera import Camera
from sdi_hw.drivers.robotiq.ft300 import FT300
from sdi_hw.drivers.robotiq.gripper import Gripper
from sdi_hw.drivers.ur.rtde.client import RTDEClient
from sdi_hw.executive.health import (
    CameraMonitor,
    FTMonitor,
    GripperMonitor,
    HealthLimits,
    HealthWatcher,
    PartMonitor,
    RTDEMonitor,
)
from sdi_hw.executive.ports import DeviceMonitor, RunView
from sdi_hw.fakes.robotiq.ft300_fake import FakeFT300
from sdi_hw.fakes.robotiq.gripper_fake import FakeGripper
from sdi_hw.fakes.ur.controller import FakeURController
from sdi_hw.fakes.webcam.fake import WebcamFake
from sdi_hw.fakes.webcam.render import RenderSettings
from sdi_hw.fakes.webcam.scene import aim_at_tag
from sdi_hw.fakes.world.kinematic import KinematicWorld
from sdi_hw.record.reader import read_record

RESULTS = Path(__file__).parent / "results" / "health.json"
LIM = HealthLimits()
PART_GOAL_S = 0.100
DECEL_GOAL_S = 0.050
WAIT_S = 15.0
Fault = Callable[[], None]


async def _until(cond: Callable[[], Any], timeout_s: float = WAIT_S) -> None:
    async with asyncio.timeout(timeout_s):
        while not cond():  # noqa: ASYNC110 - a monitor's check is a function of the clock
            await asyncio.sleep(0.005)


async def detect(monitors: list[DeviceMonitor], view: RunView, fault: Fault) -> float:
    """Healthy first, then ``fault()``: seconds until the watcher raised its fault."""
    raised = asyncio.Event()
    at: list[float] = []

    async def on_fault(device: str, err: Exception) -> None:
        at.append(time.monotonic())
        raised.set()

    w = HealthWatcher(monitors, lambda: view, on_fault)
    task = asyncio.create_task(w.run())
    try:
        await _until(lambda: w.violation() is None)
        await asyncio.sleep(0.2)
        t0 = time.monotonic()
        fault()
        async with asyncio.timeout(WAIT_S):
            await raised.wait()
        return at[0] - t0
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)


@contextlib.asynccontextmanager
async def ft_pair() -> AsyncIterator[tuple[FakeFT300, FT300]]:
    async with FakeFT300() as fake:
        async with FT300(FT300Config(port=fake.port, stale_after_s=0.05)) as s:
            await s.start_stream()
            yield fake, s


def _holding_world() -> KinematicWorld:
    w = KinematicWorld()
    f = w.flange_pose()
    f[:3, 3] = (w.p.part_home[0], w.p.part_home[1], w.p.fingertip_in_flange[2] + 0.04)
    w.set_flange_pose(f)
    return w


@contextlib.asynccontextmanager
async def gripper_pair() -> AsyncIterator[tuple[FakeGripper, Gripper]]:
    async with FakeGripper(_holding_world(), activation_s=0.05, wire_timing=True) as fake:
        cfg = GripperLinkConfig(port=fake.port, timeout_s=0.1, retries=1, reconnect_timeout_s=1.0)
        async with Gripper(cfg) as g:
            await g.activate()
            yield fake, g


async def bench_devices(n: int) -> dict[str, Any]:
    run = RunView("approach")
    out: dict[str, list[float]] = {}

    def add(name: str, v: float) -> None:
        out.setdefault(name, []).append(v)

    for _ in range(n):
        async with ft_pair() as (fake, ft):
            add("ft300_stall", await detect([FTMonitor(ft, LIM.ft_silent_s)], run,
                                            lambda f=fake: f.stall(1.0)))  # fmt: skip
        async with ft_pair() as (fake, ft):
            add("ft300_unplug", await detect([FTMonitor(ft, LIM.ft_silent_s)], run, fake.unplug))
        for hook in ("stall", "unplug"):
            async with gripper_pair() as (gf, g):
                m = GripperMonitor(g, LIM.gripper_silent_s, LIM.gripper_poll_s)

                def fault(gf: FakeGripper = gf, hook: str = hook) -> None:
                    if hook == "stall":
                        gf.stalled = True
                    else:
                        gf.unplug()

                add(f"gripper_{hook}", await detect([m], run, fault))
        async with gripper_pair() as (gf, g):
            await g.move(0.0, 150.0, 40.0)
            held = RunView("approach", True, True, time.monotonic(), 2.5)
            m = GripperMonitor(g, LIM.gripper_silent_s, LIM.gripper_poll_s)
            add("part_slip", await detect([m, PartMonitor(g)], held, gf.slip_part))
    ctrl = FakeURController(KinematicWorld())
    ports = await ctrl.start()
    client = RTDEClient("127.0.0.1", ports["rtde"], outputs=["timestamp"], inputs={})
    try:
        await client.connect()
        for _ in range(n):
            for hook in ("stall", "drop"):

                def ur_fault(hook: str = hook) -> None:
                    if hook == "stall":
                        ctrl.faults.stall("rtde", 0.5)
                    else:
                        ctrl.faults.drop("rtde")

                add(f"rtde_{hook}", await detect([RTDEMonitor(client)], run, ur_fault))
                await asyncio.sleep(0.6)
    finally:
        await client.close()
        await ctrl.stop()
    world = KinematicWorld()
    aim_at_tag(world, "hole", 0.45, tilt_deg=15.0, azimuth_deg=30, roll_deg=10)
    intr = CameraConfig(source="0").intrinsics
    cam_fake = WebcamFake(world, RenderSettings.from_intrinsics(intr), fps=15.0).start()
    p = world.p
    cfg = CameraConfig(
        source=cam_fake.url,
        hole_tag=TagLayout(tag_id=p.hole_tag_id, size_m=p.hole_tag_size_m),
        part_tag=TagLayout(tag_id=p.part_tag_id, size_m=p.part_tag_size_m),
        stall_timeout_s=1.0,
        open_timeout_s=2.0,
        reconnect_min_s=0.05,
        reconnect_max_s=0.2,
    )
    cam = Camera(cfg)
    try:
        for _ in range(n):
            await cam.start()
            await cam.next_frame()
            m = CameraMonitor(cam, LIM.camera_stalled_s, cfg.open_timeout_s)
            add("camera_stall", await detect([m], run, lambda: cam_fake.faults.stall(True)))
            cam_fake.faults.stall(False)
            await cam.stop()
    finally:
        await cam.stop()
        cam_fake.stop()
    bounds = {
        "ft300_stall": LIM.ft_silent_s,
        "ft300_unplug": LIM.ft_silent_s,
        "gripper_stall": LIM.gripper_silent_s,
        "gripper_unplug": LIM.gripper_silent_s,
        "rtde_stall": 0.05,
        "rtde_drop": 0.05,
        "camera_stall": LIM.camera_stalled_s,
        "part_slip": PART_GOAL_S,
    }
    return {
        name: {
            "n": len(v),
            "median_ms": round(statistics.median(v) * 1e3, 1),
            "max_ms": round(max(v) * 1e3, 1),
            "bound_ms": round(bounds[name] * 1e3, 1),
            "goal_ms": round((bounds[name] + 0.015) * 1e3, 1)
            if name != "part_slip"
            else round(PART_GOAL_S * 1e3, 1),
            "met": max(v) <= (bounds[name] + 0.015 if name != "part_slip" else PART_GOAL_S),
        }
        for name, v in out.items()
    }


async def sim_run(device: str, hook: str, delay_s: float) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as d:
        faults = Path(d) / "faults.toml"
        faults.write_text(
            f'[[fault]]\non = "part_grasped"\ndelay_s = {delay_s}\n'
            f'device = "{device}"\nhook = "{hook}"\n'
        )
        out = await insert_once(
            load_scenario("card"), out_dir=Path(d) / "runs", faults=str(faults), report=False
        )
        rec = read_record(out.record)
    s = out.summary
    res: dict[str, Any] = {
        "fault": f"{device}.{hook} {delay_s:g} s after the grasp",
        "state": s.state,
        "stopped_in": s.stopped_in,
        "kind": None if s.fault is None else s.fault["kind"],
        "error": None if s.fault is None else s.fault["error"],
        "record_complete": rec.complete,
    }
    states = rec.topic("/executive/state")
    fault = [m for m in states if m["to"] == "fault"]
    # When the fault fired (the simulated cell's monotonic time, as the state changes carry).
    fired = [f["t"] for f in (out.sim or {}).get("faults_fired", []) if f["hook"] == hook]
    if fired:
        at_fire = [m["to"] for m in states if float(m["t_s"]) <= fired[0]]
        res["state_at_fault_applied"] = at_fire[-1] if at_fire else None
    if fault and fired:
        t_mono = float(fault[0]["t_s"])
        res["detect_ms"] = round((t_mono - fired[0]) * 1e3, 1)
        decel = [e["t"] for e in (out.sim or {}).get("ur_events", []) if e["kind"] == "decel_start"]
        after = [t for t in decel if t >= t_mono - 0.001]
        res["fault_to_decel_ms"] = round((after[0] - t_mono) * 1e3, 1) if after else None
        res["decel_met"] = None if not after else after[0] - t_mono <= DECEL_GOAL_S
    return res


async def bench_sim() -> list[dict[str, Any]]:
    return [await sim_run("ft300", "unplug", 4.0), await sim_run("gripper", "slip_part", 12.0)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=5, help="repetitions per device fault")
    ap.add_argument("--only", choices=["devices", "sim"])
    args = ap.parse_args()
    old = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    res = dict(old)
    res["machine"] = machine()
    if args.only in (None, "devices"):
        res["devices"] = asyncio.run(bench_devices(args.n))
        print(json.dumps(res["devices"], indent=1), file=sys.stderr)
    if args.only in (None, "sim"):
        res["sim"] = asyncio.run(bench_sim())
        print(json.dumps(res["sim"], indent=1), file=sys.stderr)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps(res))


if __name__ == "__main__":
    main()
