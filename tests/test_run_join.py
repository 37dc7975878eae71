"""``sdi_hw.executive.trajectory.join_poses``: the few servo poses that start a stream where the
arm is (a stream ends ~1 mm short of its last pose on the simulated cell)."""

from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial.transform import Rotation

from sdi_hw.executive.trajectory import join_poses
from sdi_hw.geometry import pose_to_matrix


def _t(xyz: tuple[float, float, float], rotvec: tuple[float, float, float]) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    t[:3, 3] = xyz
    return t


def test_no_join_when_the_arm_is_already_there() -> None:
    here = _t((0.4, 0.1, 0.05), (np.pi, 0, 0))
    there = here.copy()
    there[0, 3] += 0.00015  # 0.15 mm: within one step
    assert join_poses(here, there, 0.2) == []


def test_join_steps_are_short_and_end_at_the_target() -> None:
    here = _t((0.4, 0.1, 0.05), (np.pi, 0, 0))
    there = _t((0.4011, 0.1, 0.0503), (np.pi - 0.01, 0.0, 0.0))
    poses = join_poses(here, there, 0.2)
    assert len(poses) == 6  # 1.14 mm in steps of at most 0.2 mm
    pts = [here[:3, 3]] + [pose_to_matrix(p)[:3, 3] for p in poses]
    steps_mm = [float(np.linalg.norm(b - a)) * 1e3 for a, b in itertools.pairwise(pts)]
    assert max(steps_mm) <= 0.2 + 1e-9
    np.testing.assert_allclose(pose_to_matrix(poses[-1]), there, atol=1e-9)


def test_join_turns_no_faster_than_its_step() -> None:
    here = _t((0.4, 0.1, 0.05), (np.pi, 0, 0))
    there = _t((0.40015, 0.1, 0.05), (np.pi - np.radians(1.0), 0.0, 0.0))  # 0.15 mm, 1 deg
    assert join_poses(here, there, 0.2) == []  # in translation alone: no join at all
    poses = join_poses(here, there, 0.2, step_deg=0.02)  # 10 deg/s over 2 ms servo periods
    assert len(poses) == 50
    rots = [Rotation.from_matrix(here[:3, :3])] + [Rotation.from_rotvec(p[3:]) for p in poses]
    turns = [np.degrees((a.inv() * b).magnitude()) for a, b in itertools.pairwise(rots)]
    assert max(turns) <= 0.02 + 1e-9
    np.testing.assert_allclose(pose_to_matrix(poses[-1]), there, atol=1e-9)
