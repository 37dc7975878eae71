"""Pose arithmetic for the procedure: shifting planned poses in the task plane, timing paths.

Planned poses are 4×4 base-frame transforms (the planner's ``tcp_pose``); the arm takes UR poses.
A path of waypoints is timed by its progress (each step's larger change of θ and ψ, so neither
angle outruns the scenario's angular speed) and resampled at the servo period with linear
position and spherical rotation interpolation, so the arm sees a smooth stream whatever the
planner's resolution; a stream that does not start where the arm is begins with a few
poses joining the two (``join_poses``). With ``ramp_s`` the progress rises to its rate and
falls back to rest over that time at each end (a trapezoid), so the stream itself brings the
arm to rest on its last pose: the stop that follows it has nothing left to decelerate.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation, Slerp

from sdi_hw.geometry import TaskFrame, angle_between_rotations, matrix_to_pose, pose_to_matrix

Matrix = NDArray[np.float64]


def to_ur(t: Matrix) -> list[float]:
    """4×4 → UR pose as plain floats (for drivers and JSON records)."""
    return [float(v) for v in matrix_to_pose(t)]


def to_matrix(pose: Sequence[float]) -> Matrix:
    return pose_to_matrix(np.asarray(pose, float))


def shift_in_plane(t: Matrix, frame: TaskFrame, dx_mm: float, dy_mm: float) -> Matrix:
    """``t`` moved by (dx, dy) mm along the task plane's floor and wall directions."""
    out = np.array(t, float)
    out[:3, 3] += (dx_mm * np.asarray(frame.floor_dir) + dy_mm * np.asarray(frame.wall_dir)) / 1e3
    return out


def plane_vector(frame: TaskFrame, v_xyz: ArrayLike) -> Matrix:
    """A task-plane vector (x floor, y wall, z normal) in the base frame."""
    x, y, z = (float(c) for c in np.asarray(v_xyz, float))
    return (
        x * np.asarray(frame.floor_dir)
        + y * np.asarray(frame.wall_dir)
        + z * np.asarray(frame.normal)
    )


def path_progress(thetas_deg: Sequence[float], psis_deg: Sequence[float]) -> NDArray[np.float64]:
    """Progress (deg) at each waypoint: the sum of each step's larger change of θ or ψ. A path
    timed by it at a rate keeps both angles at or below that rate: timed by θ alone, the
    container lid's tuck (ψ 66.8 → 80.7° while θ goes 2.3 → 1°) turned the tool at 95°/s for a
    10°/s tuck, and two trials of twenty ended in a protective stop at its start."""
    th, ps = np.asarray(thetas_deg, float), np.asarray(psis_deg, float)
    return np.concatenate([[0.0], np.cumsum(np.maximum(np.abs(np.diff(th)), np.abs(np.diff(ps))))])


def _travelled(progress_deg: ArrayLike) -> NDArray[np.float64]:
    """Progress travelled (deg) at each waypoint, from 0."""
    return np.concatenate([[0.0], np.cumsum(np.abs(np.diff(np.asarray(progress_deg, float))))])


def _trapezoid(total_deg: float, rate_deg_s: float, ramp_s: float) -> tuple[float, float, float]:
    """(peak rate, ramp time, duration) of a progress of ``total_deg`` that speeds up to
    ``rate_deg_s`` in ``ramp_s`` and slows to rest as fast (a triangle when too short to
    reach the rate)."""
    accel = rate_deg_s / ramp_s
    peak = min(rate_deg_s, float(np.sqrt(total_deg * accel)))
    ramp = peak / accel
    return peak, ramp, 2 * ramp + (total_deg - peak * ramp) / peak


def knot_times(
    progress_deg: ArrayLike, rate_deg_s: float, ramp_s: float = 0.0
) -> NDArray[np.float64]:
    """Time (s) at which each waypoint is reached when progress runs at ``rate_deg_s``
    (``ramp_s``: speeding up from rest and slowing to rest over that time at the ends)."""
    done = _travelled(progress_deg)
    total = float(done[-1])
    if ramp_s <= 0 or total <= 0:
        return done / rate_deg_s
    peak, ramp, duration = _trapezoid(total, rate_deg_s, ramp_s)
    accel = peak / ramp
    edge = peak * ramp / 2  # progress made in one ramp
    middle = ramp + (done - edge) / peak
    up = np.sqrt(2 * np.clip(done, 0, None) / accel)
    down = duration - np.sqrt(2 * np.clip(total - done, 0, None) / accel)
    return np.where(done <= edge, up, np.where(done >= total - edge, down, middle))


def progress_at(ts: ArrayLike, total_deg: float, rate_deg_s: float, ramp_s: float) -> Matrix:
    """Progress travelled (deg) at times ``ts`` on ``knot_times``' trapezoid."""
    t = np.asarray(ts, float)
    peak, ramp, duration = _trapezoid(total_deg, rate_deg_s, ramp_s)
    accel = peak / ramp
    edge = peak * ramp / 2
    up = accel * t**2 / 2
    middle = edge + peak * (t - ramp)
    down = total_deg - accel * np.clip(duration - t, 0, None) ** 2 / 2
    return np.where(t <= ramp, up, np.where(t >= duration - ramp, down, middle))


def resample(
    poses: Sequence[Matrix],
    progress_deg: ArrayLike,
    rate_deg_s: float,
    dt_s: float,
    ramp_s: float = 0.0,
) -> tuple[NDArray[np.float64], list[list[float]]]:
    """Times and UR poses along a path timed at ``rate_deg_s`` of progress (with ``ramp_s``
    at each end: ``knot_times``), one every ``dt_s``.

    The first pose is left out (the arm is there already); the last one is always included.
    Waypoints that add no progress are dropped.
    """
    if len(poses) != np.size(progress_deg):
        raise ValueError("one progress value per pose")
    t_all = knot_times(progress_deg, rate_deg_s)
    keep = np.concatenate([[True], np.diff(t_all) > 1e-9])
    t_knots = t_all[keep]
    mats = [np.asarray(p, float) for p, k in zip(poses, keep, strict=True) if k]
    if len(mats) < 2:
        return np.zeros(0), []
    if ramp_s <= 0:
        total = float(t_knots[-1])
        n = max(1, int(np.ceil(total / dt_s)))
        ts = np.linspace(0.0, total, n + 1)[1:]
        return ts, interpolate(mats, t_knots, ts)
    # Interpolated by progress, not by knot time: between two knots the rate still changes.
    p_knots = t_knots * rate_deg_s
    total_deg = float(p_knots[-1])
    duration = _trapezoid(total_deg, rate_deg_s, ramp_s)[2]
    n = max(1, int(np.ceil(duration / dt_s)))
    ts = np.linspace(0.0, duration, n + 1)[1:]
    s = np.clip(progress_at(ts, total_deg, rate_deg_s, ramp_s), 0.0, total_deg)
    return ts, interpolate(mats, p_knots, s)


def interpolate(
    mats: Sequence[Matrix], t_knots: Sequence[float] | NDArray[np.float64], ts: NDArray[np.float64]
) -> list[list[float]]:
    """UR poses at times ``ts`` between 4×4 poses ``mats`` at (increasing) ``t_knots``:
    position linear, rotation slerp. Whole arrays at once (one interp per axis, one slerp
    call): a 2 s tilt is 1000 poses, and the per-pose loop cost ~30 ms at the start of every
    stream."""
    slerp = Slerp(t_knots, Rotation.from_matrix(np.stack([m[:3, :3] for m in mats])))
    pos = np.stack([m[:3, 3] for m in mats])
    xyz = np.column_stack([np.interp(ts, t_knots, pos[:, k]) for k in range(3)])
    out: list[list[float]] = np.hstack([xyz, slerp(ts).as_rotvec()]).tolist()
    return out


def join_poses(
    here: Matrix, there: Matrix, step_mm: float, step_deg: float = np.inf
) -> list[list[float]]:
    """UR poses from ``here`` to ``there`` (4×4), at most ``step_mm`` and ``step_deg`` (the
    tool's turn) apart, ``there`` included; none when they are within both already. Position
    linear, rotation slerp (``interpolate``)."""
    gap_mm = float(np.linalg.norm(there[:3, 3] - here[:3, 3])) * 1e3
    gap_deg = float(np.degrees(angle_between_rotations(here[:3, :3], there[:3, :3])))
    if gap_mm <= step_mm and gap_deg <= step_deg:
        return []
    n = max(int(np.ceil(gap_mm / step_mm)), int(np.ceil(gap_deg / step_deg)))
    return interpolate([here, there], [0.0, 1.0], np.arange(1, n + 1) / n)


def duration_s(progress_deg: Sequence[float], rate_deg_s: float, ramp_s: float = 0.0) -> float:
    """How long a path of this progress takes at ``rate_deg_s`` (``ramp_s``: ``knot_times``)."""
    return float(knot_times(progress_deg, rate_deg_s, ramp_s)[-1])
