"""The continuous coordinated regrasp (and fixed-grasp tuck): one servo stream of the arm and
one stream of 2F targets advancing together along the planned (θ, ψ) path, with no stop
between chunks (issue 18, item 3; ``CellOptions.regrasp_continuous``).

The chunked regrasp (``Motion._coordinated``) stops the arm and waits for the fingers every
``regrasp_chunk_s``: the wrist force saws through the whole regrasp and the waits add up. Here
the gripper gets a new target in every Modbus exchange (FC23, write and read at once, one every
``GRIP_PERIOD_S``), set ``GRIP_LEAD_S`` ahead of the time schedule for the fingers' lag, and
the arm is slaved to the opening the gripper *reports*, not the one commanded: each servo
period the arm moves one step along the path (two when behind the clock), never past the
progress of the reported opening plus ``follow_tol_mm``. Slow fingers slow the arm; a finger
stuck stops it, and the motion budget then names it.

The 2F moves in position counts (0.37 mm on the simulated 2F-85; at the least speed, 20 mm/s,
a count takes ~20 ms), so the fingers open in steps, one every ~0.16 s in the card's regrasp.
An arm on the clock between them squeezes and relieves the part at each step; slaved with
no tolerance, it steps with them and the ripple is smallest (``CellOptions.follow_tol_mm``).
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from sdi_hw.config.robotiq import GRIPPER_MODELS
from sdi_hw.drivers.ur.limits import MIN_SPEED_FRACTION
from sdi_hw.executive.errors import ExecutiveError
from sdi_hw.executive.motion import MOTION_MARGIN_S, STREAM_JOIN_MM, STREAM_TIME_SLACK, together
from sdi_hw.executive.ports import Pose, WaypointLike
from sdi_hw.executive.trajectory import join_poses, knot_times, path_progress, resample, to_matrix
from sdi_hw.geometry import TaskFrame

if TYPE_CHECKING:
    from sdi_hw.executive.motion import Motion

#: One 2F exchange (a new target, the status back) at most this often (s): the issue's "one
#: Modbus request every ≈ 10 ms at 115200 baud" (an FC23 exchange is ~5 ms on the wire).
GRIP_PERIOD_S = 0.01
#: The fingers' target leads the time schedule by this much (s): the 2F's own lag.
GRIP_LEAD_S = 0.1
#: The fingers have reached the path's last opening within this (mm: more than one of the
#: 2F-85's 0.37 mm position counts), or stopped there.
END_TOL_MM = 0.5
#: The arm catches up on the clock at most this many path steps a servo period.
CATCH_UP_STEPS = 2


def monotone(openings: Sequence[float]) -> bool:
    """The openings only grow or only shrink along the path (so an opening names a place)."""
    d = np.diff(np.asarray(openings, float))
    return bool((d >= -1e-9).all() or (d <= 1e-9).all())


async def follow_openings(
    m: Motion, primitive: str, ws: Sequence[WaypointLike], rate_deg_s: float, frame: TaskFrame
) -> None:
    """Stream the arm and the fingers along ``ws`` together, the arm slaved to the reported
    opening (module docstring). ``ws`` must be ``monotone`` in opening."""
    period = m.dev.arm.servo_period_s
    mats = [m.plan.tcp_pose(w, frame) for w in ws]
    prog = path_progress([w.theta_deg for w in ws], [w.psi_deg for w in ws])
    openings = np.array([w.opening_mm for w in ws], float)
    sign = 1.0 if openings[-1] >= openings[0] else -1.0
    _, path = resample(mats, prog, rate_deg_s, period)  # one pose per period at the rate
    if not path:
        return
    step_deg = float(prog[-1]) / len(path)
    join = join_poses(to_matrix(m.dev.arm.tcp_pose()), mats[0], STREAM_JOIN_MM, rate_deg_s * period)
    poses: list[Pose] = [*join, *path]
    n_join, last = len(join), len(join) + len(path) - 1
    planned_s = len(poses) * period
    spec = GRIPPER_MODELS[m.sc.gripper.model]
    speed = min(
        max(2 * rate_deg_s * _slope_mm_deg(prog, openings), spec.speed_range_mm_s[0]),
        spec.speed_range_mm_s[1],
    )
    force = min(max(m.opt.regrasp_force_n, spec.force_range_n[0]), spec.force_range_n[1])
    tol = m.opt.follow_tol_mm
    t0 = time.monotonic()
    allowed = n_join  # the last pose index the reported opening lets the arm reach
    fingers_done = False
    i = 0

    def index_at(p_deg: float) -> int:
        return n_join + min(int(p_deg / step_deg), len(path) - 1)

    def next_pose() -> Pose | None:
        nonlocal i
        clock = n_join + int((time.monotonic() - t0) / period)
        aim = min(clock, allowed, last)
        if i < aim:
            i += min(aim - i, CATCH_UP_STEPS)
        elif i >= last and fingers_done:
            return None
        return poses[i]

    async def fingers() -> None:
        nonlocal allowed, fingers_done
        m.grip_commands += 1
        m.grip_in_flight += 1
        try:
            while True:
                t = time.monotonic()
                p_cmd = min(rate_deg_s * (t - t0 + GRIP_LEAD_S - n_join * period), prog[-1])
                target = float(np.interp(max(p_cmd, 0.0), prog, openings))
                out = await m.dev.gripper.aim(target, speed, force)
                width = float(out.width_mm)
                if out.outcome == "stopped":
                    raise ExecutiveError(f"{primitive}: the gripper stopped at {width:.1f} mm")
                p_fingers = float(np.interp(sign * (width + sign * tol), sign * openings, prog))
                allowed = last if p_fingers >= prog[-1] - 1e-9 else index_at(p_fingers)
                at_end = out.outcome != "moving" or abs(width - openings[-1]) <= END_TOL_MM
                if p_cmd >= prog[-1] and at_end:
                    fingers_done, allowed = True, last
                    return
                await _sleep_until(t + GRIP_PERIOD_S)
        finally:
            m.grip_in_flight -= 1

    m._segment(
        primitive, knot_times(prog, rate_deg_s), [w.theta_deg for w in ws], [w.psi_deg for w in ws]
    )
    m._check_safety()
    budget = planned_s * STREAM_TIME_SLACK + MOTION_MARGIN_S
    # The driver's own last bound, past the budget at any slider (its floor, 5 %, is x20).
    limit = budget / MIN_SPEED_FRACTION + MOTION_MARGIN_S
    await m._within(
        together(m.watched(m.dev.arm.servo_follow(next_pose, limit)), fingers()),
        budget,
        f"{primitive}: continuous stream of {len(poses)} poses ({planned_s:.2f} s planned at "
        f"{rate_deg_s:g} deg/s), the arm slaved to the fingers",
    )
    m.progress.theta_deg, m.progress.psi_deg = ws[-1].theta_deg, ws[-1].psi_deg
    m.progress.seg_t = ()


def _slope_mm_deg(prog: np.ndarray, openings: np.ndarray) -> float:
    """The steepest change of opening along the path (mm per degree of progress)."""
    d = np.diff(prog)
    ok = d > 1e-9
    return float(np.max(np.abs(np.diff(openings)[ok]) / d[ok])) if ok.any() else 0.0


async def _sleep_until(t: float) -> None:
    await asyncio.sleep(max(0.0, t - time.monotonic()))
