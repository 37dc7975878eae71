"""The measurements behind ``sdi selftest``'s rows, one function per device: each reads the
device through its driver, compares with its bound (``Limits``) and returns ``Row``s.

They take devices already connected (``sdi_hw.executive.cell``'s steps); the arm's version
report is ``sdi probe ur``'s (``sdi_hw.drivers.ur.probe``). Nothing here moves the arm except
``guarded_move`` and ``camera``'s trip to a taught view pose, both stated by
``selftest.statement`` first.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from sdi_hw.calibration import motion
from sdi_hw.config.cell import CellConfig
from sdi_hw.config.ur import URConfig
from sdi_hw.drivers.camera.camera import Camera
from sdi_hw.drivers.camera.locate import TagLocator
from sdi_hw.drivers.robotiq.errors import FTStaleData, GripperMajorFault
from sdi_hw.drivers.robotiq.ft300 import FT300
from sdi_hw.drivers.robotiq.gripper import Gripper
from sdi_hw.drivers.ur import probe as ur_probe
from sdi_hw.drivers.ur.arm import Arm
from sdi_hw.errors import GuardNotTripped, SdiError


@dataclass(frozen=True)
class Row:
    """One line of the table: what was measured, the bound it is held to, and the verdict."""

    name: str
    reading: str
    threshold: str
    passed: bool

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "reading": self.reading,
            "threshold": self.threshold,
            "pass": self.passed,
        }


@dataclass(frozen=True)
class Limits:
    """The bounds each row is held to (a real cell's; the simulated cell meets them too)."""

    #: How long the RTDE, FT 300 and camera streams are measured (s).
    measure_s: float = 2.0
    #: The RTDE rate may be off the configured frequency by this fraction.
    rtde_rate_tol: float = 0.02
    #: The 99th percentile and the longest RTDE inter-arrival (s, host clock).
    rtde_p99_s: float = 0.010
    rtde_max_gap_s: float = 0.100
    #: The FT 300's stream rate (Hz) and the fraction it may be off.
    ft_rate_hz: float = 100.0
    ft_rate_tol: float = 0.05
    #: The largest standard deviation of a force axis at rest (N).
    ft_noise_n: float = 0.5
    #: Each end of the 2F's open/close reached within this (s), moving at this speed (mm/s).
    gripper_timeout_s: float = 5.0
    gripper_speed_mm_s: float = 30.0
    #: The camera's frame rate may be this fraction below its configured one.
    camera_rate_tol: float = 0.2
    #: The guarded move: its depth (m), speed (m/s, ≤ 20 mm/s) and force guard (N).
    move_depth_m: float = 0.010
    move_speed_m_s: float = 0.010
    move_guard_n: float = 15.0
    #: The move is back where it started within this (m).
    move_return_m: float = 0.0005


#: The simulated cell's bounds (its fakes share the host's cores with the selftest, as the
#: health watcher's ``SHARED_HOST``): looser on timing only; the noise, the gripper, the tag
#: and the move are held to the real cell's.
SHARED_HOST = Limits(
    rtde_rate_tol=0.10,
    rtde_p99_s=0.030,
    rtde_max_gap_s=0.250,
    ft_rate_tol=0.15,
    camera_rate_tol=0.5,
)


def failed(name: str, threshold: str, exc: BaseException) -> Row:
    """A row whose measurement could not be made (the device down, a fault raised)."""
    return Row(name, f"error: {type(exc).__name__}: {exc}", threshold, False)


async def ur_link(cfg: URConfig) -> Row:
    """``sdi probe ur``'s report: model, serial number, software, Remote Control, safety."""
    threshold = "linked; robot RUNNING, safety NORMAL, Remote Control on (CB3: none)"
    args = argparse.Namespace(
        host=cfg.host,
        rtde_port=cfg.rtde_port,
        secondary_port=cfg.secondary_port,
        dashboard_port=cfg.dashboard_port,
        frequency=min(cfg.frequency_hz, 125.0),
        timeout=cfg.connect_timeout_s,
        no_dashboard=False,
    )
    r = await ur_probe.probe(args)
    reading = (
        f"{r.get('model')} s/n {r.get('serial_number')} sw {r.get('software_version')} "
        f"({r.get('controller_version')}); remote {r.get('remote_control')}; "
        f"robot {r.get('robot_mode')}, safety {r.get('safety_mode')}"
    )
    ok = (
        r.get("robot_mode") == "RUNNING"
        and r.get("safety_mode") == "NORMAL"
        and r.get("remote_control") in (True, None)
        and r.get("software_version") is not None
    )
    return Row("ur link", reading, threshold, ok)


async def rtde_stream(arm: Arm, lim: Limits) -> list[Row]:
    """The RTDE stream's rate and inter-arrival times (host clock) over ``measure_s``."""
    # The window's start counts as an arrival: a stream silent when it opens shows as a gap.
    times: list[float] = [time.monotonic()]
    arm.rtde.listeners.append(lambda s: times.append(s.received_at))
    try:
        await asyncio.sleep(lim.measure_s)
    finally:
        arm.rtde.listeners.pop()
    f = arm.config.frequency_hz
    rate_th = f"{f:.0f} Hz ± {lim.rtde_rate_tol:.0%}"
    jit_th = f"p99 ≤ {lim.rtde_p99_s * 1e3:.0f} ms, max ≤ {lim.rtde_max_gap_s * 1e3:.0f} ms"
    if len(times) < 4:
        reading = f"{len(times) - 1} states in {lim.measure_s:.1f} s"
        return [Row("rtde rate", reading, rate_th, False), Row("rtde jitter", "-", jit_th, False)]
    gaps = np.diff(times)
    rate = (len(times) - 2) / (times[-1] - times[1])
    # Over the whole window too: a stall inside it lowers the rate.
    rate = min(rate, (len(times) - 1) / lim.measure_s)
    p99, longest = float(np.percentile(gaps, 99)), float(gaps.max())
    return [
        Row("rtde rate", f"{rate:.1f} Hz", rate_th, abs(rate - f) <= lim.rtde_rate_tol * f),
        Row(
            "rtde jitter",
            f"p99 {p99 * 1e3:.1f} ms, max {longest * 1e3:.1f} ms",
            jit_th,
            p99 <= lim.rtde_p99_s and longest <= lim.rtde_max_gap_s,
        ),
    ]


def ft_version(ft: FT300) -> Row:
    ident = ft.identity
    reading = "no identity" if ident is None else f"s/n {ident.serial} firmware {ident.firmware}"
    return Row("ft300 link", reading, "identified, streaming", ident is not None)


async def ft_stream(ft: FT300, lim: Limits) -> list[Row]:
    """The stream's rate and the force's noise at rest over ``measure_s``."""
    samples = []
    stale = 0
    with ft.subscribe() as sub:
        t_end = time.monotonic() + lim.measure_s
        while (left := t_end - time.monotonic()) > 0:
            try:
                async with asyncio.timeout(left):
                    samples.append(await sub.get())
            except FTStaleData:  # first: it is a TimeoutError too
                stale += 1
            except TimeoutError:
                break
    rate_th = f"{lim.ft_rate_hz:.0f} Hz ± {lim.ft_rate_tol:.0%}, no stale stream"
    noise_th = f"std of each force axis ≤ {lim.ft_noise_n} N"
    rate = len(samples) / lim.measure_s
    rate_ok = abs(rate - lim.ft_rate_hz) <= lim.ft_rate_tol * lim.ft_rate_hz and not stale
    rows = [Row("ft300 rate", f"{rate:.1f} Hz, {stale} stale", rate_th, rate_ok)]
    if len(samples) < 10:
        return [*rows, Row("ft300 noise", f"{len(samples)} samples", noise_th, False)]
    std = np.std(np.array([s.force for s in samples]), axis=0)
    reading = "std " + " ".join(f"{v:.3f}" for v in std) + " N"
    return [*rows, Row("ft300 noise", reading, noise_th, float(std.max()) <= lim.ft_noise_n)]


async def gripper_activation(gripper: Gripper, activation_s: float) -> Row:
    """Activation (done by ``connect_gripper``): active, no major fault."""
    st = gripper.last_status or await gripper.read_status()
    return Row(
        "2f activation",
        f"activated in {activation_s:.2f} s, gFLT 0x{st.gFLT:02X}",
        "activated, no major fault",
        st.activated and not isinstance(st.fault(), GripperMajorFault),
    )


async def gripper_open_close(gripper: Gripper, lim: Limits) -> Row:
    """One open, close, open, each end reached within ``gripper_timeout_s``."""
    spec = gripper.model
    th = f"open and closed ends reached, each within {lim.gripper_timeout_s:.0f} s"
    ends = []
    try:
        for width in (spec.stroke_mm, 0.0, spec.stroke_mm):
            t0 = time.monotonic()
            async with asyncio.timeout(lim.gripper_timeout_s):
                res = await gripper.move(width, speed_mm_s=lim.gripper_speed_mm_s)
            ends.append(f"{res.outcome} {res.width_mm:.1f} mm {time.monotonic() - t0:.1f} s")
            if res.outcome != "reached":
                return Row("2f open/close", "; ".join(ends), th, False)
    except (SdiError, OSError) as exc:  # a gripper fault, a lost link, a timeout
        return failed("2f open/close", th, exc)
    return Row("2f open/close", "; ".join(ends), th, True)


async def camera_rows(
    camera: Camera, locator: TagLocator, tag_id: int, where: str, lim: Limits, fps: float
) -> list[Row]:
    """The frame rate over ``measure_s`` and the tag ``tag_id`` seen in the last frame."""
    rate_th = f"≥ {fps * (1 - lim.camera_rate_tol):.1f} fps"
    first = await camera.next_frame(0, lim.measure_s + 5.0)
    last = first
    t_end = time.monotonic() + lim.measure_s
    with contextlib.suppress(TimeoutError):
        while time.monotonic() < t_end:
            last = await camera.next_frame(last.seq, max(t_end - time.monotonic(), 0.05))
    span = last.stamp - first.stamp
    rate = (last.seq - first.seq) / span if span > 0 else 0.0
    rows = [Row("camera rate", f"{rate:.1f} fps", rate_th, rate >= fps * (1 - lim.camera_rate_tol))]
    tags = await locator.detect(await camera.next_frame(last.seq, 5.0))
    seen = sorted(s.tag_id for s in tags.sightings)
    reading = f"tags {seen} from {where}, mean level {tags.mean_level:.0f}"
    return [*rows, Row("camera tag", reading, f"tag {tag_id} seen", tag_id in seen)]


async def view_pose(arm: Arm, cell: CellConfig, speed: float) -> None:
    """To ``[poses].view_hole`` (stated first), bounded and timed."""
    pose = cell.poses["view_hole"].tcp_pose
    await motion.move_to(arm, pose, speed, 0.5)
    await motion.wait_at_rest(arm)


async def guarded_move(arm: Arm, ft: FT300, lim: Limits) -> Row:
    """``move_depth_m`` straight down at ``move_speed_m_s`` with the force guard, and back."""
    depth = lim.move_depth_m * 1e3
    th = (
        f"{depth:.0f} mm down and back at {lim.move_speed_m_s * 1e3:.0f} mm/s, "
        f"|ΔF| < {lim.move_guard_n:.0f} N, back within {lim.move_return_m * 1e3:.1f} mm"
    )
    start = [float(v) for v in arm.tcp_pose()]
    with ft.subscribe() as sub:
        f0 = np.array((await sub.get()).force)
        peak = [0.0]

        def tripped(sample: Any) -> bool:
            df = float(np.linalg.norm(np.array(sample.force) - f0))
            peak[0] = max(peak[0], df)
            return df >= lim.move_guard_n

        try:
            res = await arm.move_until(
                (0.0, 0.0, -1.0),
                lim.move_speed_m_s,
                sub,
                tripped,
                max_distance_m=lim.move_depth_m,
            )
        except GuardNotTripped:  # the whole depth in free space: what is expected
            res = None
    low = float(arm.tcp_pose()[2])
    await motion.move_to(arm, start, lim.move_speed_m_s * 2, 0.1)
    await motion.wait_at_rest(arm)
    back = float(np.linalg.norm(np.array(arm.tcp_pose()[:3]) - np.array(start[:3])))
    reading = (
        f"{(start[2] - low) * 1e3:.1f} mm down, peak |ΔF| {peak[0]:.1f} N, "
        f"back within {back * 1e3:.2f} mm" + (", guard tripped" if res is not None else "")
    )
    return Row("guarded move", reading, th, res is None and back <= lim.move_return_m)
