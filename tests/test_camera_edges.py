"""Edge-fit corner refinement (``sdi_hw.drivers.camera.tags.fit_tag_edges``) on rendered frames: the
corners it gives against the renderer's truth, the head-on tilt it makes measurable, and the
cases where it must step aside and leave AprilTag's corners."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from test_camera_helpers import LENS

from sdi_hw.config.camera import CameraConfig
from sdi_hw.drivers.camera.averaging import average_poses
from sdi_hw.drivers.camera.tags import (
    TagDetector,
    camera_matrix,
    estimate_tag_pose,
    fit_tag_edges,
    tag_object_points,
)
from sdi_hw.fakes.webcam.render import RenderSettings, TagRenderer
from sdi_hw.fakes.webcam.scene import camera_facing
from sdi_hw.fakes.world.base import TaggedBody
from sdi_hw.geometry import angle_between_rotations

TAG = np.eye(4)


@pytest.fixture(scope="module")
def renderer() -> TagRenderer:
    return TagRenderer(RenderSettings.from_intrinsics(LENS))


def _jpeg(img: np.ndarray) -> np.ndarray:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])
    assert ok
    return cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)


def _true_corners(t_cam_tag: np.ndarray, size: float) -> np.ndarray:
    rvec, _ = cv2.Rodrigues(t_cam_tag[:3, :3])
    px, _ = cv2.projectPoints(
        tag_object_points(size), rvec, t_cam_tag[:3, 3], camera_matrix(LENS), np.asarray(LENS.dist)
    )
    return px.reshape(4, 2)


@pytest.mark.parametrize("blur", [0.6, 1.2])
@pytest.mark.parametrize("tilt", [0.0, 35.0])
def test_fitted_corners_are_closer_to_the_truth_than_apriltags(blur, tilt) -> None:
    r = TagRenderer(RenderSettings.from_intrinsics(LENS, blur_sigma_px=blur))
    raw = TagDetector(CameraConfig(intrinsics=LENS), fit_edges=False)
    cam = camera_facing(TAG, 0.5, tilt_deg=tilt, azimuth_deg=30, roll_deg=15)
    err_raw, err_fit = [], []
    for _ in range(3):
        img, truth = r.render(cam, [TaggedBody("t", 1, 0.02, TAG)])
        img = _jpeg(img)
        (s,) = raw.detect(img)
        fitted = fit_tag_edges(img, s.corners, LENS)
        assert fitted is not None
        expected = _true_corners(truth[1], 0.02)
        err_raw.append(np.linalg.norm(s.corners - expected, axis=1).mean())
        err_fit.append(np.linalg.norm(fitted - expected, axis=1).mean())
    assert np.mean(err_fit) < 0.03, err_fit
    assert np.mean(err_fit) < np.mean(err_raw), (err_fit, err_raw)


@pytest.mark.parametrize(("size", "distance"), [(0.02, 0.4), (0.02, 0.6), (0.03, 0.6)])
def test_head_on_orientation_within_half_degree_over_10_frames(renderer, size, distance) -> None:
    """The tag on the optical axis, facing the lens: the case AprilTag's corners alone miss
    (0.6–1.3° on these three views); the default detector fits the edges."""
    detector = TagDetector(CameraConfig(intrinsics=LENS))
    cam = camera_facing(TAG, distance, azimuth_deg=30, roll_deg=15)
    poses = []
    for _ in range(10):
        img, truth = renderer.render(cam, [TaggedBody("t", 1, size, TAG)])
        (s,) = detector.detect(_jpeg(img))
        pose = estimate_tag_pose(s.corners, size, LENS)
        assert pose is not None and pose.reprojection_px < 0.1
        poses.append(pose.t_cam_tag)
    avg = average_poses(poses, 0.003, np.radians(2.0))
    t = truth[1]
    assert np.linalg.norm(avg.t[:3, 3] - t[:3, 3]) < 1e-3
    assert np.degrees(angle_between_rotations(avg.t[:3, :3], t[:3, :3])) < 0.5


def _frame_and_corners(renderer: TagRenderer, cam: np.ndarray, **kw: object):
    img, truth = renderer.render(cam, [TaggedBody("t", 1, 0.03, TAG)], **kw)  # type: ignore[arg-type]
    return img, _true_corners(truth[1], 0.03)


def test_tag_cut_by_the_image_border_keeps_apriltags_corners(renderer) -> None:
    cam = camera_facing(TAG, 0.4)
    img, corners = _frame_and_corners(renderer, cam)
    shift = np.array([corners[:, 0].min() - 2.0, 0.0])  # the left edge two pixels from x = 0
    assert (
        fit_tag_edges(
            np.ascontiguousarray(np.roll(img, -int(shift[0]), axis=1)), corners - shift, LENS
        )
        is None
    )


def test_half_covered_tag_is_not_refined(renderer) -> None:
    """Two sides run into the cover: their edge points are not on one straight line."""
    img, corners = _frame_and_corners(renderer, camera_facing(TAG, 0.4), occluded={1})
    assert fit_tag_edges(img, corners, LENS) is None


def test_no_edges_in_a_plain_frame() -> None:
    flat = np.full((1080, 1920), 120, np.uint8)
    corners = np.array([[900.0, 480], [1020, 480], [1020, 600], [900, 600]])
    assert fit_tag_edges(flat, corners, LENS) is None


def test_refinement_can_be_switched_off(renderer) -> None:
    img, _ = renderer.render(camera_facing(TAG, 0.4), [TaggedBody("t", 1, 0.03, TAG)])
    (fit,) = TagDetector(CameraConfig(intrinsics=LENS)).detect(img)
    (raw,) = TagDetector(CameraConfig(intrinsics=LENS), fit_edges=False).detect(img)
    shift = np.linalg.norm(fit.corners - raw.corners, axis=1)
    assert 0 < shift.max() < 1.0
