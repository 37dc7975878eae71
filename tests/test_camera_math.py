"""Pose averaging with outlier rejection, the flange-pose history, and the base-frame chain."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sdi_hw.config.camera import CameraConfig, TagLayout
from sdi_hw.drivers.camera.averaging import average_poses
from sdi_hw.drivers.camera.camera import Camera
from sdi_hw.drivers.camera.errors import PoseUnavailable
from sdi_hw.drivers.camera.locate import FrameTags, TagLocator
from sdi_hw.drivers.camera.pose_history import PoseHistory
from sdi_hw.drivers.camera.tags import TagSighting, camera_matrix, tag_object_points
from sdi_hw.geometry import angle_between_rotations, pose_to_matrix


def _pose(xyz, rotvec=(0.0, 0.0, 0.0)) -> np.ndarray:
    return pose_to_matrix([*xyz, *rotvec])


def test_average_rejects_outliers_and_keeps_the_rest() -> None:
    rng = np.random.default_rng(1)
    good = [_pose(0.3 + rng.normal(0, 1e-4, 3), rng.normal(0, 1e-3, 3)) for _ in range(8)]
    bad = [_pose((0.32, 0.3, 0.3)), _pose((0.3, 0.3, 0.3), (0.2, 0.0, 0.0))]
    avg = average_poses(good + bad, 0.003, np.radians(2))
    assert set(avg.outliers) == {8, 9} and len(avg.inliers) == 8
    assert np.linalg.norm(avg.t[:3, 3] - 0.3) < 2e-4
    assert angle_between_rotations(avg.t[:3, :3], np.eye(3)) < 2e-3
    assert avg.spread_m < 5e-4


def test_average_of_nothing_is_an_error() -> None:
    with pytest.raises(ValueError, match="no poses"):
        average_poses([], 0.003, 0.03)


def test_history_interpolates_position_and_rotation() -> None:
    h = PoseHistory()
    h.add(1.0, [0.1, 0.0, 0.5, 0.0, 0.0, 0.0])
    h.add(2.0, _pose((0.3, 0.0, 0.5), (0.0, 0.0, np.pi / 2)))
    mid = h.at(1.25)
    assert np.allclose(mid[:3, 3], (0.15, 0.0, 0.5))
    expect = Rotation.from_rotvec([0, 0, np.pi / 8]).as_matrix()
    assert angle_between_rotations(mid[:3, :3], expect) < 1e-9
    assert np.allclose(h.at(2.0), _pose((0.3, 0.0, 0.5), (0.0, 0.0, np.pi / 2)))


def test_history_holds_briefly_then_refuses() -> None:
    h = PoseHistory(hold_s=0.05)
    with pytest.raises(PoseUnavailable, match="no flange pose"):
        h.at(1.0)
    h.add(1.0, _pose((0.1, 0.2, 0.3)))
    assert np.allclose(h.at(1.04)[:3, 3], (0.1, 0.2, 0.3))
    with pytest.raises(PoseUnavailable, match="state stream"):
        h.at(1.2)
    with pytest.raises(PoseUnavailable, match="older than"):
        h.at(0.5)


def test_history_refuses_bad_input() -> None:
    h = PoseHistory()
    h.add(1.0, _pose((0, 0, 0)))
    with pytest.raises(ValueError, match="increase"):
        h.add(1.0, _pose((0, 0, 0)))
    with pytest.raises(ValueError, match="6-vector"):
        h.add(2.0, [1.0, 2.0, 3.0])


def _sighting(cfg: CameraConfig, tag_id: int, size: float, t_cam_tag: np.ndarray) -> TagSighting:
    import cv2

    rvec, _ = cv2.Rodrigues(t_cam_tag[:3, :3])
    px, _ = cv2.projectPoints(
        tag_object_points(size),
        rvec,
        t_cam_tag[:3, 3],
        camera_matrix(cfg.intrinsics),
        np.asarray(cfg.intrinsics.dist),
    )
    px = px.reshape(4, 2)
    return TagSighting(tag_id, "tag36h11", 0, 80.0, px.mean(axis=0), px)


def test_base_frame_chain_uses_the_flange_pose_at_each_frame_time() -> None:
    """T_base_body = T_base_flange(t) · T_flange_cam · T_cam_tag · T_tag_body, frame by frame:
    the arm moves between frames and the tag stays put in the base frame."""
    layout = TagLayout(tag_id=2, size_m=0.03, body_in_tag=(0.01, 0.0, -0.02, 0.0, 0.0, 0.3))
    cfg = CameraConfig(source="http://127.0.0.1:9/x", hole_tag=layout, min_sightings=3)
    t_flange_cam = pose_to_matrix(cfg.cam_in_flange)
    t_base_tag = _pose((0.5, 0.1, 0.0), (0.02, -0.01, 0.4))
    history = PoseHistory()
    frames = []
    for i in range(6):
        stamp = 10.0 + 0.1 * i
        flange = _pose((0.5 + 0.01 * i, 0.1, 0.45), (np.pi, 0.0, 0.0)) @ _pose(
            (0, 0, 0), (0, 0.02 * i, 0)
        )
        history.add(stamp, flange)
        t_cam_tag = np.linalg.inv(flange @ t_flange_cam) @ t_base_tag
        frames.append(FrameTags(i + 1, stamp, stamp, 100.0, [_sighting(cfg, 2, 0.03, t_cam_tag)]))
    loc = TagLocator(Camera(cfg), cfg, flange_pose_at=history.at)
    res = loc.fuse(layout, "hole", frames)
    assert res.seen and res.used == 6
    assert np.linalg.norm(res.t_base_tag[:3, 3] - t_base_tag[:3, 3]) < 1e-6
    assert angle_between_rotations(res.t_base_tag[:3, :3], t_base_tag[:3, :3]) < 1e-6
    assert np.allclose(res.t_base_body, t_base_tag @ pose_to_matrix(layout.body_in_tag))
    loc._executor.shutdown()


def test_fuse_says_why_a_tag_is_not_seen() -> None:
    cfg = CameraConfig(source="http://127.0.0.1:9/x", min_sightings=3)
    t = _pose((0.0, 0.0, 0.4), (np.pi, 0.0, 0.0))
    other = _sighting(cfg, 7, 0.03, t)
    frames = [FrameTags(i, i, i, 100.0, [other]) for i in range(5)]
    loc = TagLocator(Camera(cfg), cfg)
    res = loc.fuse(cfg.hole_tag, "hole", frames)
    assert not res.seen and res.t_base_body is None and res.other_ids == (7,)
    assert "tag 2 not seen: in 0 of 5 frames, need 3" in res.reason and "[7]" in res.reason
    dark = [FrameTags(i, i, i, 0.5, []) for i in range(5)]
    assert "all 5 frames black" in loc.fuse(cfg.hole_tag, "hole", dark).reason
    loc._executor.shutdown()


def test_face_along_turns_only_the_tilt() -> None:
    from sdi_hw.drivers.camera.locate import face_along

    true = _pose((0.5, 0.1, 0.0), (0.0, 0.0, 0.7))  # a tag flat on the table, yawed 0.7 rad
    tilted = true @ _pose((0, 0, 0), (np.radians(1.5), 0.0, 0.0))
    fixed, turned = face_along(tilted, (0.0, 0.0, 1.0))
    assert abs(turned - 1.5) < 1e-6
    assert np.allclose(fixed[:3, 2], (0, 0, 1)) and np.allclose(fixed[:3, 3], true[:3, 3])
    assert angle_between_rotations(fixed[:3, :3], true[:3, :3]) < 1e-3  # yaw kept
    same, none = face_along(true, (0.0, 0.0, 2.0))  # any length
    assert none < 1e-6 and np.allclose(same, true)
