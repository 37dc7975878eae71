"""Rigid transforms, UR poses and the task plane of a hole."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sdi_hw.geometry import (
    TaskFrame,
    angle_between_rotations,
    hole_pose_matrix,
    invert,
    matrix_to_pose,
    pose_inv,
    pose_to_matrix,
    pose_trans,
    rotate_about,
    rotvec_matrix,
    se2,
)

coord = st.floats(-2, 2, allow_nan=False)
rotvec = st.floats(-1.8, 1.8, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(coord, coord, coord, rotvec, rotvec, rotvec)
def test_ur_pose_round_trip(x, y, z, rx, ry, rz) -> None:
    pose = np.array([x, y, z, rx, ry, rz])
    t = pose_to_matrix(pose)
    back = pose_to_matrix(matrix_to_pose(t))
    assert np.allclose(t, back, atol=1e-9)
    assert np.allclose(invert(t) @ t, np.eye(4), atol=1e-9)


@settings(max_examples=300, deadline=None)
@given(st.floats(-4, 4), st.floats(-4, 4), st.floats(-4, 4), st.sampled_from([1.0, 1e-7, 1e-13]))
def test_rotvec_matrix_is_scipys(rx, ry, rz, scale) -> None:
    from scipy.spatial.transform import Rotation

    r = np.array([rx, ry, rz]) * scale
    expected = Rotation.from_rotvec(r).as_matrix()
    assert np.allclose(rotvec_matrix(*r), expected, atol=1e-12, rtol=0)


def test_known_ur_pose() -> None:
    # the tool pointing straight down: a half turn about x
    t = pose_to_matrix([0.4, -0.1, 0.3, np.pi, 0.0, 0.0])
    assert np.allclose(t[:3, 2], [0, 0, -1])
    assert np.allclose(t[:3, 3], [0.4, -0.1, 0.3])


def test_pose_trans_and_inv_match_urscript_semantics() -> None:
    a = np.array([0.1, 0.2, 0.3, 0.0, 0.0, np.pi / 2])
    b = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
    c = pose_trans(a, b)
    assert np.allclose(c[:3], [0.1, 0.3, 0.3])  # b's x is a's y after the quarter turn
    assert np.allclose(pose_trans(a, pose_inv(a)), 0, atol=1e-12)


def test_bad_pose_shape() -> None:
    with pytest.raises(ValueError, match="6 numbers"):
        pose_to_matrix([1, 2, 3])


def test_planar() -> None:
    assert np.allclose(rotate_about([2.0, 1.0], [1.0, 1.0], np.pi / 2), [1.0, 2.0])
    t = se2(1.0, 2.0, np.pi)
    assert np.allclose(t @ [1, 0, 1], [0, 2, 1])


def test_level_task_frame() -> None:
    f = TaskFrame.level([0.5, 0.1, 0.02], np.pi / 2)
    assert np.allclose(f.floor_dir, [0, 1, 0]) and np.allclose(f.wall_dir, [0, 0, 1])
    assert np.allclose(f.to_base([0.1, 0.02]), [0.5, 0.2, 0.04])
    assert np.allclose(f.to_plane(f.to_base([0.03, -0.01])), [0.03, -0.01])
    assert np.allclose(f.gravity_in_plane(), [0, -1])
    # planar rotations turn about the plane normal, counter-clockwise in (floor, wall)
    assert np.allclose(f.planar_rotation(np.pi / 2) @ f.floor_dir, f.wall_dir)


def test_vertical_task_frame() -> None:
    f = TaskFrame.vertical([0.3, 0.6, 0.4], [0, -1, 0])
    assert np.allclose(f.floor_dir, [0, 0, 1]) and np.allclose(f.wall_dir, [0, -1, 0])
    # gravity points along the floor, back into the corner wall at G
    assert np.allclose(f.gravity_in_plane(), [-1, 0])
    with pytest.raises(ValueError, match="horizontal"):
        TaskFrame.vertical([0, 0, 0], [0, 0.5, 0.5])


def test_hole_pose_round_trip_and_validation() -> None:
    f = TaskFrame.level([0.5, 0.1, 0.02], 0.3)
    h = hole_pose_matrix(f)
    assert np.linalg.det(h[:3, :3]) == pytest.approx(1.0)
    g = TaskFrame.from_hole_pose(h)
    assert np.allclose(g.matrix, f.matrix)
    with pytest.raises(ValueError, match="perpendicular"):
        TaskFrame(np.zeros(3), np.array([1.0, 0, 0]), np.array([1.0, 0, 0]))


def test_angle_between_rotations() -> None:
    a = pose_to_matrix([0, 0, 0, 0, 0, 0.3])[:3, :3]
    b = pose_to_matrix([0, 0, 0, 0, 0, -0.2])[:3, :3]
    assert angle_between_rotations(a, b) == pytest.approx(0.5)
