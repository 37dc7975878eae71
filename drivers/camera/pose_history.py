"""Timestamped flange poses from the arm's state stream, interpolated at a frame's time.

The camera driver does not import the UR driver: the executive feeds ``PoseHistory.add``
from the arm's state stream (``actual_TCP_pose`` with a zero TCP offset is the flange) and
passes ``history.at`` — or any ``Callable[[float], 4×4]`` — to the locator.
"""

from __future__ import annotations

import bisect
import threading
from collections import deque
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation, Slerp

from sdi_hw.drivers.camera.errors import PoseUnavailable
from sdi_hw.geometry import pose_to_matrix

Array = NDArray[np.float64]
FlangePoseAt = Callable[[float], Array]

#: 10 s of history at the RTDE rate (500 Hz on e-Series, 40 s at 125 Hz on CB3). A frame is
#: matched with the flange pose at its capture stamp, however late it is decoded; with 2 s a
#: busy host (two simulated cells at once) located hole frames 2.3 and 3.1 s after capture and
#: ``locate_hole`` faulted ("older than the pose history"), the arm standing still at its view
#: pose all along. How old a sighting may be is the executive's check (``vision_max_age_s``).
DEFAULT_CAPACITY = 5000
#: A frame up to this much newer than the newest pose takes the newest pose (s): one RTDE
#: period at 125 Hz is 8 ms, so 50 ms tolerates a few late packets but not a stopped stream.
DEFAULT_HOLD_S = 0.05


class PoseHistory:
    """A ring of (stamp, pose) with interpolation; thread-safe (the stream may feed it)."""

    def __init__(self, capacity: int = DEFAULT_CAPACITY, hold_s: float = DEFAULT_HOLD_S) -> None:
        self._stamps: deque[float] = deque(maxlen=capacity)
        self._poses: deque[Array] = deque(maxlen=capacity)
        self._hold_s = hold_s
        self._lock = threading.Lock()

    def add(self, stamp: float, pose: Sequence[float] | ArrayLike) -> None:
        """Record a pose (a UR ``[x, y, z, rx, ry, rz]`` or a 4×4) at ``stamp`` (monotonic s)."""
        p = np.asarray(pose, float)
        t = pose_to_matrix(p) if p.shape == (6,) else p
        if t.shape != (4, 4):
            raise ValueError(f"a pose is a UR 6-vector or a 4×4 matrix, got shape {p.shape}")
        with self._lock:
            if self._stamps and stamp <= self._stamps[-1]:
                raise ValueError(f"pose stamps must increase: {stamp} after {self._stamps[-1]}")
            self._stamps.append(float(stamp))
            self._poses.append(t.copy())

    def __len__(self) -> int:
        with self._lock:
            return len(self._stamps)

    def at(self, stamp: float) -> Array:
        """The flange pose at ``stamp``: linear in position, slerp in rotation."""
        with self._lock:
            stamps = list(self._stamps)
            poses = list(self._poses)
        if not stamps:
            raise PoseUnavailable("no flange pose recorded yet")
        if stamp > stamps[-1]:
            if stamp - stamps[-1] <= self._hold_s:
                return poses[-1].copy()
            raise PoseUnavailable(
                f"frame at {stamp:.3f} s is {stamp - stamps[-1]:.3f} s newer than the newest "
                f"flange pose (more than {self._hold_s} s): is the arm's state stream running?"
            )
        if stamp < stamps[0]:
            raise PoseUnavailable(
                f"frame at {stamp:.3f} s is older than the pose history (from {stamps[0]:.3f} s)"
            )
        i = bisect.bisect_left(stamps, stamp)
        if stamps[i] == stamp:
            return poses[i].copy()
        t0, t1 = stamps[i - 1], stamps[i]
        a = (stamp - t0) / (t1 - t0)
        p0, p1 = poses[i - 1], poses[i]
        slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([p0[:3, :3], p1[:3, :3]])))
        out = np.eye(4)
        out[:3, :3] = slerp([a]).as_matrix()[0]
        out[:3, 3] = (1 - a) * p0[:3, 3] + a * p1[:3, 3]
        return out
