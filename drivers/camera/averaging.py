"""Average a tag's pose over several frames, rejecting outliers around the median."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

Array = NDArray[np.float64]


@dataclass(frozen=True)
class AveragedPose:
    """The mean of the inlier poses and how much they and the outliers spread."""

    t: Array
    inliers: tuple[int, ...]
    outliers: tuple[int, ...]
    #: RMS distance (m) and RMS angle (rad) of the inliers from the mean.
    spread_m: float
    spread_rad: float


def average_poses(poses: list[Array], max_dev_m: float, max_dev_rad: float) -> AveragedPose:
    """Robust mean of 4×4 poses: reject those farther than the limits from the median.

    The centre is the per-axis median position and the medoid rotation (the sample with the
    least total angle to the others), so up to half the samples may be wrong. The result is
    the mean position and ``Rotation.mean`` of the samples that pass both limits.
    """
    if not poses:
        raise ValueError("no poses to average")
    stack = np.asarray(poses, float)
    pos = stack[:, :3, 3]
    rots = Rotation.from_matrix(stack[:, :3, :3])
    centre = np.median(pos, axis=0)
    pair = np.array([(rots[i].inv() * rots).magnitude() for i in range(len(rots))])
    medoid = rots[int(np.argmin(pair.sum(axis=1)))]
    d_pos = np.linalg.norm(pos - centre, axis=1)
    d_rot = (medoid.inv() * rots).magnitude()
    keep = (d_pos <= max_dev_m) & (d_rot <= max_dev_rad)
    idx = np.flatnonzero(keep)
    if idx.size == 0:  # everything disagrees: fall back on the robust centre alone
        idx = np.array([int(np.argmin(d_pos + d_rot))])
    mean_p = pos[idx].mean(axis=0)
    mean_r = rots[idx].mean()
    t = np.eye(4)
    t[:3, :3] = mean_r.as_matrix()
    t[:3, 3] = mean_p
    spread_m = float(np.sqrt(np.mean(np.sum((pos[idx] - mean_p) ** 2, axis=1))))
    spread_rad = float(np.sqrt(np.mean((mean_r.inv() * rots[idx]).magnitude() ** 2)))
    out = tuple(int(i) for i in np.flatnonzero(~np.isin(np.arange(len(poses)), idx)))
    return AveragedPose(t, tuple(int(i) for i in idx), out, spread_m, spread_rad)
