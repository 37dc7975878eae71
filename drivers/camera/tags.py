"""AprilTag detection (pyapriltags) and each tag's camera-frame pose from its corners.

The tag frame, as written in ``docs/camera.md`` and implemented here on the driver's side:
origin at the centre, z out of the printed face, x right and y up as printed (printed = the
``cv2.aruco`` DICT_APRILTAG_36h11 image). The edge length is the black border's outer edge.
Object corners are given to ``cv2.solvePnP`` in the order SOLVEPNP_IPPE_SQUARE requires:
top-left (−s/2, +s/2, 0), top-right (+s/2, +s/2, 0), bottom-right (+s/2, −s/2, 0),
bottom-left (−s/2, −s/2, 0).

pyapriltags reports a tag's corners counter-clockwise as seen in the image, starting at the
printed top-right corner: (top-right, top-left, bottom-left, bottom-right). :data:`TO_IPPE`
reorders them (checked against a rendered tag in ``tests/test_camera_tags.py``).

AprilTag puts pixel centres at (x + 0.5, y + 0.5); OpenCV at integer coordinates (a
maintainer's answer in AprilRobotics/apriltag#121, and measured: a tag centred on pixel
(960, 540) is reported at (960.5, 540.5)). Corners are shifted by :data:`APRILTAG_PIXEL_OFFSET`
before ``solvePnP``; uncorrected, that half pixel is ~0.15 mm of lateral error at 0.45 m.
With ``quad_decimate`` > 1 and ``refine_edges`` off the corners are off by a further half
decimated pixel (AprilRobotics/apriltag#345), so keep ``refine_edges`` on.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
import pyapriltags
from numpy.typing import NDArray

from drivers.camera.errors import BadImage
from sdi_hw.config.camera import CameraConfig, Intrinsics

Array = NDArray[np.float64]

#: pyapriltags corner i → IPPE_SQUARE corner order (TL, TR, BR, BL).
TO_IPPE = (1, 0, 3, 2)
#: AprilTag pixel coordinates minus this are OpenCV pixel coordinates.
APRILTAG_PIXEL_OFFSET = 0.5


@dataclass(frozen=True)
class TagSighting:
    """One decoded tag in one image; ``corners`` in IPPE order (TL, TR, BR, BL), pixels."""

    tag_id: int
    family: str
    hamming: int
    decision_margin: float
    center: Array
    corners: Array = field(repr=False)


@dataclass(frozen=True)
class TagPose:
    """A tag's pose in the camera's optical frame and the RMS corner reprojection error."""

    t_cam_tag: Array
    reprojection_px: float

    @property
    def distance_m(self) -> float:
        return float(np.linalg.norm(self.t_cam_tag[:3, 3]))


def camera_matrix(intr: Intrinsics) -> Array:
    return np.array([[intr.fx, 0.0, intr.cx], [0.0, intr.fy, intr.cy], [0.0, 0.0, 1.0]])


def tag_object_points(size_m: float) -> Array:
    """The tag's corners in its own frame, IPPE_SQUARE order, (4, 3)."""
    h = size_m / 2
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def as_grey(image: np.ndarray) -> NDArray[np.uint8]:
    """An 8-bit single-channel view of a grey, BGR or BGRA frame; :class:`BadImage` if not."""
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8:
        kind = getattr(image, "dtype", type(image).__name__)
        raise BadImage(f"expected an 8-bit image, got {kind}")
    if image.ndim == 2:
        grey = image
    elif image.ndim == 3 and image.shape[2] == 3:
        grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    elif image.ndim == 3 and image.shape[2] == 4:
        grey = cv2.cvtColor(image, cv2.COLOR_BGRA2GRAY)
    else:
        raise BadImage(f"expected a grey or BGR image, got shape {image.shape}")
    if grey.shape[0] < 16 or grey.shape[1] < 16:
        raise BadImage(f"image too small: {grey.shape[1]}×{grey.shape[0]}")
    return np.ascontiguousarray(grey)


class TagDetector:
    """pyapriltags with the configured family, decimation and threads; one thread at a time."""

    def __init__(self, cfg: CameraConfig) -> None:
        self.cfg = cfg
        self._det = pyapriltags.Detector(
            families=cfg.family,
            nthreads=cfg.threads,
            quad_decimate=cfg.decimation,
            quad_sigma=cfg.quad_sigma,
            refine_edges=int(cfg.refine_edges),
            decode_sharpening=cfg.decode_sharpening,
        )

    def detect(self, image: np.ndarray) -> list[TagSighting]:
        """Every tag decoded with at most ``max_hamming`` bit errors and enough margin."""
        grey = as_grey(image)
        out = []
        for d in self._det.detect(grey):
            if d.hamming > self.cfg.max_hamming or d.decision_margin < self.cfg.min_decision_margin:
                continue
            corners = np.asarray(d.corners, float)[list(TO_IPPE)] - APRILTAG_PIXEL_OFFSET
            fam = d.tag_family.decode() if isinstance(d.tag_family, bytes) else str(d.tag_family)
            out.append(
                TagSighting(
                    int(d.tag_id),
                    fam,
                    int(d.hamming),
                    float(d.decision_margin),
                    np.asarray(d.center, float) - APRILTAG_PIXEL_OFFSET,
                    corners,
                )
            )
        return out


def estimate_tag_pose(
    corners: Array, size_m: float, intr: Intrinsics, *, refine: bool = True
) -> TagPose | None:
    """The tag's pose from its four corners (IPPE order); None if the corners are degenerate.

    IPPE_SQUARE gives the two planar solutions; the one with the smaller reprojection error is
    kept and refined by Levenberg–Marquardt on the full distortion model.
    """
    img = np.asarray(corners, np.float64).reshape(4, 1, 2)
    if not np.all(np.isfinite(img)):
        return None
    obj = tag_object_points(size_m)
    k = camera_matrix(intr)
    dist = np.asarray(intr.dist, float)
    try:
        n, rvecs, tvecs, errs = cv2.solvePnPGeneric(
            obj, img, k, dist, flags=cv2.SOLVEPNP_IPPE_SQUARE
        )
    except cv2.error:
        return None
    if not n:
        return None
    best = int(np.argmin(np.asarray(errs).ravel())) if errs is not None else 0
    rvec, tvec = rvecs[best], tvecs[best]
    if refine:
        try:
            rvec, tvec = cv2.solvePnPRefineLM(obj, img, k, dist, rvec.copy(), tvec.copy())
        except cv2.error:
            pass
    proj, _ = cv2.projectPoints(obj, rvec, tvec, k, dist)
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(4, 2) - img.reshape(4, 2)) ** 2, axis=1))))
    t = np.eye(4)
    t[:3, :3] = cv2.Rodrigues(rvec)[0]
    t[:3, 3] = np.asarray(tvec, float).ravel()
    if t[2, 3] <= 0 or not np.all(np.isfinite(t)):
        return None
    return TagPose(t, rms)
