"""Render the cell's AprilTags as the wrist camera sees them (pinhole + OpenCV distortion).

The tag frame, written once in ``docs/camera.md`` and implemented here on the fake's side:
origin at the tag's centre, z out of the printed face, x to the right and y up as printed
(printed = the image ``cv2.aruco.generateImageMarker`` makes, its first row at the top). The
edge length is the outer edge of the black border (8 of the 10 cells of a 36h11 tag with its
white quiet zone). Corners: top-left (−s/2, +s/2, 0), top-right (+s/2, +s/2, 0), bottom-right
(+s/2, −s/2, 0), bottom-left (−s/2, −s/2, 0).

Only the tags are drawn: for each image pixel near a tag, its undistorted ray is intersected
with the tag plane and the printed texture is sampled there (``cv2.remap``), so distortion
bends the tag's edges exactly as the lens model says. Blur, exposure gain and sensor noise
follow.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import cast

import cv2
import numpy as np
from numpy.typing import NDArray

from sdi_hw.config.camera import Intrinsics
from sdi_hw.fakes.webcam.board import board_texture, paper_half_m, px_per_square
from sdi_hw.fakes.world.base import Array, PrintedBoard, TaggedBody

#: tag36h11: 6×6 data cells inside a one-cell black border = 8 cells across the edge length.
TAG_CELLS = 8
#: White quiet zone printed around the black border, in cells (detectors need it).
QUIET_CELLS = 1
#: Points closer than this in front of the lens are not drawn (m).
NEAR_M = 0.02
#: Samples along each edge of a tag when finding its bounding box under distortion.
EDGE_SAMPLES = 9
#: Texture resolution bounds (pixels per cell): at least 2 so edges stay sharp when tiny.
MIN_PX_PER_CELL, MAX_PX_PER_CELL = 2, 48

Image = NDArray[np.uint8]


@dataclass(frozen=True)
class RenderSettings:
    """Camera model and image look of the fake."""

    width: int = 1920
    height: int = 1080
    fx: float = 1400.0
    fy: float = 1400.0
    cx: float = 960.0
    cy: float = 540.0
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    #: Grey levels (0–255) of the plain background, the tag's black and its white, before gain.
    background: float = 120.0
    black_level: float = 25.0
    white_level: float = 225.0
    #: Exposure: every scene level is multiplied by this, then clipped to 255.
    exposure_gain: float = 1.0
    #: Gaussian sensor noise (grey levels, σ) and optical blur (pixels, σ; 0 = none).
    noise_sigma: float = 1.0
    blur_sigma_px: float = 0.6

    @classmethod
    def from_intrinsics(cls, intr: Intrinsics, **look: float) -> RenderSettings:
        """Settings with the driver's configured intrinsics (the fake is a perfect calibration)."""
        return cls(
            width=intr.width,
            height=intr.height,
            fx=intr.fx,
            fy=intr.fy,
            cx=intr.cx,
            cy=intr.cy,
            dist=intr.dist,
            **look,
        )

    @property
    def camera_matrix(self) -> Array:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])


class TagRenderer:
    """Draws tag36h11 tags into grey frames; not thread-safe (one render thread owns it)."""

    def __init__(self, settings: RenderSettings | None = None, seed: int = 0) -> None:
        self.s = s = settings or RenderSettings()
        self._k = s.camera_matrix
        self._dist = np.array(s.dist, float)
        self._rays = _undistorted_rays(s)
        self._dict = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
        self._textures: dict[tuple[int, int], Image] = {}
        self._rng = np.random.default_rng(seed)
        self._noise = self._noise_field(seed)

    # --- public ---------------------------------------------------------------------------
    def render(
        self,
        t_base_cam: Array,
        bodies: list[TaggedBody],
        *,
        shown_id: dict[int, int] | None = None,
        occluded: set[int] | frozenset[int] = frozenset(),
        black: bool = False,
        boards: Sequence[PrintedBoard] = (),
    ) -> tuple[Image, dict[int, Array]]:
        """One grey frame, and the true camera-frame pose of every tag drawn in it (the
        boards are drawn first, under the tags)."""
        s = self.s
        if black:
            return np.zeros((s.height, s.width), np.uint8), {}
        bg = _level(s.background, s.exposure_gain)
        img = np.full((s.height, s.width), bg, np.uint8)
        t_cam_base = _invert(t_base_cam)
        truth: dict[int, Array] = {}
        regions: list[tuple[int, int, int, int]] = []
        for board in boards:
            roi = self._draw_board(img, t_cam_base @ board.t_base_board, board)
            if roi is not None:
                regions.append(roi)
        for body in bodies:
            t_cam_tag = t_cam_base @ body.t_base_tag
            shown = (shown_id or {}).get(body.tag_id, body.tag_id)
            roi = self._draw_tag(img, t_cam_tag, body.size_m, shown)
            if roi is None:
                continue
            truth[body.tag_id] = t_cam_tag
            regions.append(roi)
            if body.tag_id in occluded:
                self._occlude(img, t_cam_tag, body.size_m, bg)
        if s.blur_sigma_px > 0:
            pad = int(np.ceil(3 * s.blur_sigma_px)) + 1
            for x0, y0, x1, y1 in regions:
                xa, ya = max(x0 - pad, 0), max(y0 - pad, 0)
                xb, yb = min(x1 + pad, s.width), min(y1 + pad, s.height)
                patch = np.ascontiguousarray(img[ya:yb, xa:xb])
                img[ya:yb, xa:xb] = cv2.GaussianBlur(patch, (0, 0), s.blur_sigma_px)
        if s.noise_sigma > 0:
            img = self._add_noise(img)
        return img, truth

    # --- drawing --------------------------------------------------------------------------
    def _draw_tag(self, img: Image, t_cam_tag: Array, size: float, shown: int) -> tuple | None:
        s = self.s
        half = size / 2 * (TAG_CELLS + 2 * QUIET_CELLS) / TAG_CELLS
        depth = float(t_cam_tag[2, 3])
        ppc = int(
            np.clip(
                np.ceil(s.fx * size / TAG_CELLS / max(depth, NEAR_M)),
                MIN_PX_PER_CELL,
                MAX_PX_PER_CELL,
            )
        )
        return self.draw_plane(img, t_cam_tag, (half, half), lambda: self._texture(shown, ppc))

    def _draw_board(self, img: Image, t_cam_board: Array, board: PrintedBoard) -> tuple | None:
        s, spec = self.s, board.spec
        pps = px_per_square(spec, s.fx, float(t_cam_board[2, 3]))
        lo, hi = s.black_level * s.exposure_gain, s.white_level * s.exposure_gain
        half = paper_half_m(spec)
        return self.draw_plane(img, t_cam_board, half, lambda: board_texture(spec, pps, lo, hi))

    def draw_plane(
        self,
        img: Image,
        t_cam_plane: Array,
        half: tuple[float, float],
        texture: Callable[[], Image],
    ) -> tuple[int, int, int, int] | None:
        """Draw a printed rectangle (its frame: centre, z out of the print, x right, y up as
        printed; ``half`` its half-extents in x and y, m) textured with ``texture()`` (first
        row at the top as printed); the image region drawn, or None when not in view."""
        s = self.s
        r, t = t_cam_plane[:3, :3], t_cam_plane[:3, 3]
        if r[:, 2] @ t >= 0:  # the printed face points away from the lens
            return None
        outline = _rect_outline(*half)
        cam_pts = outline @ r.T + t
        if np.any(cam_pts[:, 2] < NEAR_M):
            return None
        rvec, _ = cv2.Rodrigues(r)
        px, _ = cv2.projectPoints(outline, rvec, t, self._k, self._dist)
        px = px.reshape(-1, 2)
        x0 = int(np.floor(px[:, 0].min())) - 1
        y0 = int(np.floor(px[:, 1].min())) - 1
        x1 = int(np.ceil(px[:, 0].max())) + 2
        y1 = int(np.ceil(px[:, 1].max())) + 2
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, s.width), min(y1, s.height)
        if x1 <= x0 or y1 <= y0:
            return None
        tex = texture()
        rows, cols = tex.shape[:2]
        # Pixel rays (undistorted, normalised) → the plane (the inverse homography) → texture
        # pixels; texture pixel i covers [i, i+1): its centre is i + 0.5, hence the −0.5.
        to_tex = np.array(
            [
                [cols / (2 * half[0]), 0.0, cols / 2 - 0.5],
                [0.0, -rows / (2 * half[1]), rows / 2 - 0.5],
                [0.0, 0.0, 1.0],
            ]
        )
        h = to_tex @ np.linalg.inv(np.column_stack([r[:, 0], r[:, 1], t]))
        maps = cv2.perspectiveTransform(self._rays[y0:y1, x0:x1], h)
        patch = np.ascontiguousarray(img[y0:y1, x0:x1])
        cv2.remap(tex, maps, None, cv2.INTER_LINEAR, dst=patch, borderMode=cv2.BORDER_TRANSPARENT)
        img[y0:y1, x0:x1] = patch
        return x0, y0, x1, y1

    def _occlude(self, img: Image, t_cam_tag: Array, size: float, bg: int) -> None:
        """Cover the tag's left half (as printed) and its quiet zone with background."""
        half = size / 2 * (TAG_CELLS + 2 * QUIET_CELLS) / TAG_CELLS
        patch = np.array([[-half, half, 0], [0, half, 0], [0, -half, 0], [-half, -half, 0]])
        rvec, _ = cv2.Rodrigues(t_cam_tag[:3, :3])
        px, _ = cv2.projectPoints(patch, rvec, t_cam_tag[:3, 3], self._k, self._dist)
        cv2.fillConvexPoly(img, np.round(px.reshape(-1, 2)).astype(np.int32), int(bg))

    def _texture(self, tag_id: int, ppc: int) -> Image:
        key = (tag_id, ppc)
        tex = self._textures.get(key)
        if tex is None:
            s = self.s
            marker = cv2.aruco.generateImageMarker(
                self._dict, tag_id, TAG_CELLS * ppc, borderBits=1
            )
            q = QUIET_CELLS * ppc
            marker = cv2.copyMakeBorder(marker, q, q, q, q, cv2.BORDER_CONSTANT, value=255)
            lo = s.black_level * s.exposure_gain
            hi = s.white_level * s.exposure_gain
            tex = np.clip(lo + (hi - lo) * (marker / 255.0), 0, 255).round().astype(np.uint8)
            self._textures[key] = tex
        return tex

    # --- camera model and noise -----------------------------------------------------------
    def _noise_field(self, seed: int) -> tuple[Image, Image]:
        """A noise field a little larger than a frame; each frame adds a random crop of it."""
        s = self.s
        rng = np.random.default_rng(seed + 1)
        n = rng.normal(0.0, s.noise_sigma, (s.height + 64, s.width + 64))
        n = np.clip(np.round(n), -255, 255)
        return np.maximum(n, 0).astype(np.uint8), np.maximum(-n, 0).astype(np.uint8)

    def _add_noise(self, img: Image) -> Image:
        s = self.s
        dy, dx = self._rng.integers(0, 64, 2)
        pos = self._noise[0][dy : dy + s.height, dx : dx + s.width]
        neg = self._noise[1][dy : dy + s.height, dx : dx + s.width]
        return cast(Image, cv2.subtract(cv2.add(img, pos), neg))  # cv2's stubs: any Mat


@functools.lru_cache(maxsize=4)
def _undistorted_rays(s: RenderSettings) -> NDArray[np.float32]:
    """Normalised undistorted coordinates (x/z, y/z) of every pixel centre, (H, W, 2).

    Computed once per camera model (iterating ``undistortPoints`` to convergence over two
    million pixels takes about half a second) and shared read-only by renderers.
    """
    u, v = np.meshgrid(np.arange(s.width, dtype=np.float64), np.arange(s.height, dtype=np.float64))
    dist = np.array(s.dist, float)
    if not np.any(dist):
        rays = np.stack([(u - s.cx) / s.fx, (v - s.cy) / s.fy], axis=-1).astype(np.float32)
    else:
        pts = np.stack([u, v], axis=-1).reshape(-1, 1, 2)
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10)
        und = cv2.undistortPoints(pts, s.camera_matrix, dist, R=None, P=None, criteria=criteria)
        rays = und.reshape(s.height, s.width, 2).astype(np.float32)
    rays.setflags(write=False)
    return rays


def _level(value: float, gain: float) -> int:
    return int(np.clip(round(value * gain), 0, 255))


def _invert(t: Array) -> Array:
    out = np.eye(4)
    out[:3, :3] = t[:3, :3].T
    out[:3, 3] = -t[:3, :3].T @ t[:3, 3]
    return out


def _rect_outline(half_x: float, half_y: float) -> Array:
    """Points along the edges of a rectangle of half-extents ``half_x``, ``half_y`` in its
    plane, (N, 3)."""
    a = np.linspace(-half_x, half_x, EDGE_SAMPLES)
    b = np.linspace(-half_y, half_y, EDGE_SAMPLES)
    ex, ey = np.full_like(a, half_x), np.full_like(b, half_y)
    xs = np.concatenate([a, ex, a[::-1], -ex])
    ys = np.concatenate([ey, b[::-1], -ey, b])
    return np.stack([xs, ys, np.zeros_like(xs)], axis=-1)
