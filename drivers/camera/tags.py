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

The corners are then refined by :func:`fit_tag_edges`: each of the four outer edges of the black
border is located to sub-pixel precision at every pixel along it (a blurred-step fit to the
profile across the edge), the edge points are undistorted, a straight line is fitted to each
side, and the corners are the lines' intersections, distorted back to pixels. Seen head-on, a
small tag's tilt is carried only by hundredths of a pixel of perspective in its edge lengths;
the line fits (hundreds of edge samples instead of four corner estimates) bring the head-on
orientation error of a 10-frame average on the fake from up to 1.3° to about 0.3° or less
(``docs/camera.md``). ``TagDetector(cfg, fit_edges=False)`` gives AprilTag's corners alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
import pyapriltags
from numpy.typing import NDArray
from scipy.special import ndtr

from sdi_hw.config.camera import CameraConfig, Intrinsics
from sdi_hw.drivers.camera.errors import BadImage

Array = NDArray[np.float64]

#: pyapriltags corner i → IPPE_SQUARE corner order (TL, TR, BR, BL).
TO_IPPE = (1, 0, 3, 2)
#: AprilTag pixel coordinates minus this are OpenCV pixel coordinates.
APRILTAG_PIXEL_OFFSET = 0.5

# Edge fitting (:func:`fit_tag_edges`). A cell is 1/8 of the border's edge length; the black
# border is one cell wide, the white quiet zone outside it one cell too.
#: First pass: half-width of the profile across an edge (cells) and samples kept this far from
#: the corners (cells), before the edge's blur is known.
EDGE_FIRST_WINDOW_CELLS, EDGE_FIRST_MARGIN_CELLS = 0.5, 0.6
#: Later passes: half-width = this many σ of the measured edge blur, within [min px, max cells]…
EDGE_WINDOW_SIGMAS, EDGE_WINDOW_MIN_PX, EDGE_WINDOW_MAX_CELLS = 3.5, 1.0, 0.6
#: Never wider than this either way (pixels): wider only adds noise.
EDGE_WINDOW_MAX_PX = 6.0
#: …and corner margin = this many σ, at least this many cells.
EDGE_MARGIN_SIGMAS, EDGE_MIN_MARGIN_CELLS = 3.0, 0.3
#: Profile sample spacing across the edge and sample spacing along it (pixels).
EDGE_PROFILE_STEP_PX, EDGE_ALONG_STEP_PX = 0.25, 1.0
#: Passes (each re-centres the profiles on the previous pass's edges); Gauss–Newton steps of
#: the per-profile edge fit in each pass after the first.
EDGE_PASSES, EDGE_GAUSS_NEWTON_STEPS = 3, 3
#: Refinement is abandoned (AprilTag's corners kept) below this cell size or contrast, above
#: this RMS line-fit residual, or if a corner would move farther than this (pixels / grey levels).
EDGE_MIN_CELL_PX = 2.0
EDGE_MIN_CONTRAST = 20.0
EDGE_MAX_RESIDUAL_PX = 0.5
EDGE_MAX_SHIFT_PX = 2.0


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

    def __init__(self, cfg: CameraConfig, *, fit_edges: bool = True) -> None:
        self.cfg = cfg
        #: Refine AprilTag's corners by :func:`fit_tag_edges` (off: AprilTag's own corners).
        self.fit_edges = fit_edges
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
            if self.fit_edges:
                fitted = fit_tag_edges(grey, corners, self.cfg.intrinsics)
                if fitted is not None:
                    corners = fitted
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


def fit_tag_edges(
    grey: NDArray[np.uint8], corners: Array, intr: Intrinsics, passes: int = EDGE_PASSES
) -> Array | None:
    """Sub-pixel corners (IPPE order, pixels) from straight-line fits to the border's 4 edges.

    ``corners`` are a first estimate (AprilTag's) within a pixel or so. Per pass, profiles are
    sampled across each side every pixel along it (bilinear) and normalised between the tag's
    dark and light levels. The first pass places each edge where the area under its profile
    says a sharp step would be, and measures the edge's blur σ; later passes narrow the profile
    to ±3.5 σ (keep clear of the corners by 3 σ) and fit a blurred step Φ((x − x0)/σ) to each.
    The edge points are undistorted, a total-least-squares line is fitted per side, and
    adjacent lines are intersected and distorted back to pixels. None (keep the first estimate)
    if the tag is too small or faint, runs off the image, an edge is not straight (occluded,
    bent) or a corner would move more than :data:`EDGE_MAX_SHIFT_PX`.
    """
    c = np.asarray(corners, np.float64).reshape(4, 2)
    if not np.all(np.isfinite(c)):
        return None
    k = camera_matrix(intr)
    dist = np.asarray(intr.dist, float)
    out, sigma = c, None
    for _ in range(max(passes, 1)):
        fitted = _fit_edges_once(grey, out, k, dist, sigma)
        if fitted is None:
            return None
        out, sigma = fitted
    if np.max(np.linalg.norm(out - c, axis=1)) > EDGE_MAX_SHIFT_PX:
        return None
    return out


def _fit_edges_once(
    grey: NDArray[np.uint8], c: Array, k: Array, dist: Array, sigma: float | None
) -> tuple[Array, float] | None:
    """One pass; ``sigma`` is the edge blur (px) measured by the last pass, None at first.

    Returns the corners and the blur measured now (25–75 % rise of the profiles / 1.349).
    """
    centre = c.mean(axis=0)
    sides = []  # (points on the side (T, 2), outward normal, profile offsets (O,))
    for i in range(4):
        a, b = c[i], c[(i + 1) % 4]
        along = b - a
        length = float(np.linalg.norm(along))
        if length < 8 * EDGE_MIN_CELL_PX:
            return None
        along /= length
        normal = np.array([-along[1], along[0]])
        if normal @ (a - centre) < 0:
            normal = -normal
        # Border width across this side: 1/8 of the way to the opposite side (foreshortening).
        opposite = (c[(i + 2) % 4] + c[(i + 3) % 4]) / 2
        cell_across = abs(float(normal @ (opposite - (a + b) / 2))) / 8
        if cell_across < EDGE_MIN_CELL_PX:
            return None
        if sigma is None:
            w = EDGE_FIRST_WINDOW_CELLS * cell_across
            margin = EDGE_FIRST_MARGIN_CELLS * length / 8
        else:
            w = min(EDGE_WINDOW_SIGMAS * sigma, EDGE_WINDOW_MAX_CELLS * cell_across)
            margin = max(EDGE_MARGIN_SIGMAS * sigma, EDGE_MIN_MARGIN_CELLS * length / 8)
        w = float(np.clip(w, EDGE_WINDOW_MIN_PX, EDGE_WINDOW_MAX_PX))
        offsets = np.arange(-w, w + 1e-9, EDGE_PROFILE_STEP_PX)
        ts = np.arange(margin, length - margin + 1e-9, EDGE_ALONG_STEP_PX)
        sides.append((a + ts[:, None] * along, normal, offsets))
    grid = [base[:, None, :] + offs[None, :, None] * n for base, n, offs in sides]
    allpts = np.concatenate([g.reshape(-1, 2) for g in grid])
    x0, y0 = np.floor(allpts.min(axis=0)).astype(int) - 1
    x1, y1 = np.ceil(allpts.max(axis=0)).astype(int) + 2
    if x0 < 0 or y0 < 0 or x1 > grey.shape[1] or y1 > grey.shape[0]:
        return None
    roi = grey[y0:y1, x0:x1].astype(np.float32)
    # remap wants a map narrower than 32767 on each side: lay the points out in rows of 256.
    npts = len(allpts)
    maps = np.zeros((-(-npts // 256) * 256, 2), np.float32)
    maps[:npts] = allpts - (x0, y0)
    values = cv2.remap(roi, maps.reshape(-1, 256, 2), None, cv2.INTER_LINEAR).reshape(-1)[:npts]
    profiles, start = [], 0
    for g in grid:
        n = g.shape[0] * g.shape[1]
        profiles.append(values[start : start + n].reshape(g.shape[:2]))
        start += n
    dark = float(np.median(np.concatenate([p[:, :3].ravel() for p in profiles])))
    light = float(np.median(np.concatenate([p[:, -3:].ravel() for p in profiles])))
    if light - dark < EDGE_MIN_CONTRAST:
        return None
    lines, rises = [], []
    for (base, n, offs), prof in zip(sides, profiles, strict=True):
        frac = np.clip((prof - dark) / (light - dark), 0.0, 1.0)
        # Where each profile crosses 25 % and 75 % (counting samples below: robust to noise).
        rises.append(np.sum((frac >= 0.25) & (frac < 0.75), axis=1) * EDGE_PROFILE_STEP_PX)
        # A sharp step at x0 has ∫ frac dx over [−w, w] = w − x0.
        x_edge = offs[-1] - np.trapezoid(frac, offs, axis=1)
        if sigma is not None:
            x_edge = _erf_fit(frac, offs, x_edge, sigma)
        pts = base + x_edge[:, None] * n
        und = cv2.undistortPoints(pts.reshape(-1, 1, 2), k, dist, criteria=_UNDISTORT).reshape(
            -1, 2
        )
        mean = und.mean(axis=0)
        _, sv, vt = np.linalg.svd(und - mean, full_matrices=False)
        rms_px = float(sv[1]) / np.sqrt(len(und)) * k[0, 0]
        if rms_px > EDGE_MAX_RESIDUAL_PX:
            return None
        nrm = np.array([-vt[0, 1], vt[0, 0]])
        lines.append(np.array([nrm[0], nrm[1], -nrm @ mean]))
    corners_n = []
    for i in range(4):
        x = np.cross(lines[i - 1], lines[i])  # side i−1 ends and side i starts at corner i
        if abs(x[2]) < 1e-12:
            return None
        corners_n.append(x[:2] / x[2])
    pts3 = np.column_stack([np.asarray(corners_n), np.ones(4)])
    px, _ = cv2.projectPoints(pts3, np.zeros(3), np.zeros(3), k, dist)
    corners_px = np.asarray(px, dtype=np.float64).reshape(4, 2)  # float64 in, float64 out
    if not np.all(np.isfinite(corners_px)):
        return None
    return corners_px, max(float(np.median(np.concatenate(rises))) / 1.349, EDGE_PROFILE_STEP_PX)


def _erf_fit(frac: Array, offs: Array, x0: Array, sigma: float) -> Array:
    """Each profile's edge by Gauss–Newton on ``frac ≈ Φ((x − x0)/σ)`` from ``x0``.

    A blurred step's least-squares position: the samples on the slope carry the weight and the
    plateaus (noise only) next to none, so it is less noisy than the area estimate and less
    biased by a window that cuts the slope short.
    """
    x = x0.copy()
    for _ in range(EDGE_GAUSS_NEWTON_STEPS):
        u = (offs[None, :] - x[:, None]) / sigma
        r = frac - ndtr(u)
        j = -np.exp(-0.5 * u * u) / (sigma * np.sqrt(2 * np.pi))  # d model / d x0
        x += np.sum(j * r, axis=1) / np.maximum(np.sum(j * j, axis=1), 1e-12)
        x = np.clip(x, offs[0], offs[-1])
    return x


#: Undistortion iterated to convergence (OpenCV's default of 5 iterations is not enough).
_UNDISTORT = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10)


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
