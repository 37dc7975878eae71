"""Tag detection and pose on rendered frames (in-process, no HTTP): the tag-frame convention,
corner order, pixel-centre offset, accuracy over 0.3–0.6 m, and refusals of bad input."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from test_camera_helpers import LENS

from sdi_hw.config.camera import CameraConfig
from sdi_hw.drivers.camera.averaging import average_poses
from sdi_hw.drivers.camera.errors import BadImage
from sdi_hw.drivers.camera.tags import TagDetector, estimate_tag_pose, tag_object_points
from sdi_hw.fakes.webcam.render import RenderSettings, TagRenderer
from sdi_hw.fakes.webcam.scene import camera_facing
from sdi_hw.fakes.world.base import TaggedBody
from sdi_hw.geometry import angle_between_rotations, invert

TAG = np.eye(4)


@pytest.fixture(scope="module")
def renderer() -> TagRenderer:
    return TagRenderer(RenderSettings.from_intrinsics(LENS))


@pytest.fixture(scope="module")
def detector() -> TagDetector:
    return TagDetector(CameraConfig(intrinsics=LENS))


def _jpeg_round_trip(img: np.ndarray) -> np.ndarray:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])
    assert ok
    return cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)


def _view(distance: float, tilt: float = 0.0, shift=(0.0, 0.0)) -> np.ndarray:
    cam = camera_facing(TAG, distance, tilt_deg=tilt, azimuth_deg=35, roll_deg=20)
    cam[:3, 3] += cam[:3, :3] @ np.array([shift[0], shift[1], 0.0])
    return cam


def test_corners_come_in_ippe_order_on_the_printed_tag(renderer, detector) -> None:
    """Corner 0 is the printed top-left (−s/2, +s/2): the convention, checked once."""
    size = 0.03
    cam = _view(0.35, tilt=25)
    img, truth = renderer.render(cam, [TaggedBody("t", 4, size, TAG)])
    (s,) = detector.detect(img)
    t = truth[4]
    rvec, _ = cv2.Rodrigues(t[:3, :3])
    expected, _ = cv2.projectPoints(
        tag_object_points(size), rvec, t[:3, 3], renderer._k, np.asarray(LENS.dist)
    )
    err = np.linalg.norm(s.corners - expected.reshape(4, 2), axis=1)
    assert err.max() < 0.3, err


def test_apriltag_half_pixel_offset_is_removed(detector) -> None:
    """A tag centred on pixel (960, 540) is reported there, not at AprilTag's (960.5, 540.5)."""
    flat = TagRenderer(RenderSettings(noise_sigma=0.0, blur_sigma_px=0.0))
    tag = np.diag([1.0, -1.0, -1.0, 1.0])
    tag[:3, 3] = (0.0, 0.0, 0.4)
    img, _ = flat.render(np.eye(4), [TaggedBody("t", 1, 0.03, tag)])
    (s,) = TagDetector(CameraConfig()).detect(img)
    assert np.allclose(s.center, (960.0, 540.0), atol=0.05)


@pytest.mark.parametrize("size", [0.02, 0.03])
@pytest.mark.parametrize("distance", [0.3, 0.45, 0.6])
@pytest.mark.parametrize("tilt", [0.0, 35.0])
def test_pose_within_1mm_and_half_degree_over_10_frames(
    renderer, detector, size, distance, tilt
) -> None:
    cam = _view(distance, tilt, shift=(0.06, -0.04))
    poses = []
    for _ in range(10):
        img, truth = renderer.render(cam, [TaggedBody("t", 3, size, TAG)])
        (s,) = detector.detect(_jpeg_round_trip(img))
        pose = estimate_tag_pose(s.corners, size, LENS)
        assert pose is not None and pose.reprojection_px < 0.5
        poses.append(pose.t_cam_tag)
    avg = average_poses(poses, 0.003, np.radians(2.0))
    t = truth[3]
    assert np.linalg.norm(avg.t[:3, 3] - t[:3, 3]) < 1e-3
    assert np.degrees(angle_between_rotations(avg.t[:3, :3], t[:3, :3])) < 0.5


def test_pose_is_in_the_optical_frame(renderer, detector) -> None:
    """z forward: a tag straight ahead has t ≈ (0, 0, d); its z axis points back at the lens."""
    tag = np.eye(4)
    cam = camera_facing(tag, 0.4)
    img, _ = renderer.render(cam, [TaggedBody("t", 9, 0.03, tag)])
    (s,) = detector.detect(img)
    pose = estimate_tag_pose(s.corners, 0.03, LENS)
    assert pose is not None
    assert np.allclose(pose.t_cam_tag[:3, 3], (0, 0, 0.4), atol=5e-4)
    assert pose.t_cam_tag[2, 2] < -0.99  # tag z towards the camera
    assert np.allclose(invert(pose.t_cam_tag) @ pose.t_cam_tag, np.eye(4))


def test_black_and_plain_frames_have_no_tags(detector) -> None:
    assert detector.detect(np.zeros((1080, 1920), np.uint8)) == []
    assert detector.detect(np.full((1080, 1920, 3), 128, np.uint8)) == []


def test_wrong_id_is_reported_as_the_id_printed(renderer, detector) -> None:
    img, _ = renderer.render(_view(0.4), [TaggedBody("t", 1, 0.03, TAG)], shown_id={1: 5})
    assert [s.tag_id for s in detector.detect(img)] == [5]


def test_occluded_tag_is_not_decoded(renderer, detector) -> None:
    img, truth = renderer.render(_view(0.4), [TaggedBody("t", 1, 0.03, TAG)], occluded={1})
    assert 1 in truth  # it was drawn, then covered
    assert detector.detect(img) == []


def test_other_family_does_not_decode_36h11(renderer) -> None:
    img, _ = renderer.render(_view(0.4), [TaggedBody("t", 1, 0.03, TAG)])
    assert TagDetector(CameraConfig(family="tag25h9")).detect(img) == []


def test_tag_facing_away_is_not_drawn(renderer) -> None:
    cam = _view(0.4)
    away = TAG @ np.diag([1.0, -1.0, -1.0, 1.0])  # flipped: printed face points away
    img, truth = renderer.render(cam, [TaggedBody("t", 1, 0.03, away)])
    assert truth == {} and img.std() < 3  # only noise on the background


@pytest.mark.parametrize(
    "image",
    [
        np.zeros((1080, 1920), np.float32),
        np.zeros((1080, 1920, 2), np.uint8),
        np.zeros((8, 8), np.uint8),
        [[0, 1], [2, 3]],
    ],
    ids=["float", "two-channel", "tiny", "list"],
)
def test_bad_images_are_refused_before_opencv(detector, image) -> None:
    with pytest.raises(BadImage):
        detector.detect(image)


@pytest.mark.parametrize(
    "corners",
    [np.zeros((4, 2)), np.full((4, 2), np.nan), np.array([[0, 0], [1, 1], [2, 2], [3, 3.0]])],
    ids=["one-point", "nan", "collinear"],
)
def test_degenerate_corners_give_no_pose_not_an_opencv_error(corners) -> None:
    assert estimate_tag_pose(corners, 0.03, LENS) is None
