"""The camera's intrinsics and distortion from board views: ``cv2.calibrateCameraExtended``
(Zhang's method and a Levenberg–Marquardt refinement of the reprojection error), with the
checks that say when the views cannot determine them.

The model is the cell file's: fx, fy, cx, cy and OpenCV's (k1, k2, p1, p2, k3) with k3 held
at 0 (a webcam's mild distortion; a free k3 trades off against k1 and k2 over a board that
does not reach the image corners). The checks, each a ``CalibrationRefused`` naming what is
missing: at least ``MIN_VIEWS`` views with the board found; the board's orientations in the
camera frame spread over at least ``MIN_TILT_SPREAD_DEG`` (a planar target seen from one
direction does not fix the focal length: all views alike is refused); a view whose
reprojection RMS is over ``OUTLIER_FACTOR`` times the median (and above ``OUTLIER_FLOOR_PX``)
is dropped and the fit redone, refused if fewer than ``MIN_VIEWS`` remain; and the fit's own
standard deviations within ``MAX_STD_REL`` of the focal lengths and ``MAX_STD_PX`` of the
principal point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from sdi_hw.calibration.board_detect import BoardView, board_pose
from sdi_hw.calibration.errors import CalibrationRefused
from sdi_hw.config.camera import Intrinsics
from sdi_hw.drivers.camera.tags import camera_matrix

#: The issue asks for at least 15 poses.
MIN_VIEWS = 15
MIN_TILT_SPREAD_DEG = 20.0
OUTLIER_FACTOR = 4.0
OUTLIER_FLOOR_PX = 0.5
#: The fit's standard deviations must be within these (relative for fx, fy; px for cx, cy).
MAX_STD_REL = 0.002
MAX_STD_PX = 1.0
FLAGS = cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_K3
CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)


@dataclass(frozen=True)
class CameraFit:
    """The intrinsics found, how well they fit, which views were used and which dropped."""

    intrinsics: Intrinsics
    rms_px: float
    view_rms_px: list[float]
    used: list[int]
    dropped: dict[int, str]
    std: dict[str, float]
    tilt_spread_deg: float
    #: Per used view: the residuals (projected minus seen, px) and where they were seen.
    residuals: list[np.ndarray] = field(repr=False, default_factory=list)
    points: list[np.ndarray] = field(repr=False, default_factory=list)

    def to_json(self) -> dict[str, Any]:
        k = self.intrinsics
        return {
            "camera": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "dist": list(k.dist)},
            "image": [k.width, k.height],
            "residuals": {
                "rms_px": self.rms_px,
                "view_rms_px": self.view_rms_px,
                "max_px": max(float(np.abs(r).max()) for r in self.residuals),
            },
            "stderr": self.std,
            "views_used": [k + 1 for k in self.used],
            "views_dropped": {str(k + 1): why for k, why in self.dropped.items()},
            "tilt_spread_deg": self.tilt_spread_deg,
        }


def tilt_spread_deg(views: list[BoardView], guess: Intrinsics) -> float:
    """The largest angle between two views' board normals in the camera frame (the file's
    intrinsics are close enough for this)."""
    normals = [board_pose(v.obj, v.img, guess)[:3, 2] for v in views]
    worst = 0.0
    for i, a in enumerate(normals):
        for b in normals[i + 1 :]:
            worst = max(worst, math.degrees(math.acos(float(np.clip(a @ b, -1.0, 1.0)))))
    return worst


def fit_intrinsics(
    views: list[BoardView], image_size: tuple[int, int], guess: Intrinsics
) -> CameraFit:
    """Intrinsics from ``views`` (the module's docstring), starting from ``guess``."""
    _enough(len(views), "views with the board found")
    spread = tilt_spread_deg(views, guess)
    if spread < MIN_TILT_SPREAD_DEG:
        raise CalibrationRefused(
            f"the board's orientations in the camera frame span {spread:.1f} deg (at least "
            f"{MIN_TILT_SPREAD_DEG:.0f} needed): views this alike cannot fix the focal length"
        )
    used = list(range(len(views)))
    dropped: dict[int, str] = {}
    while True:
        sol = _calibrate([views[i] for i in used], image_size, guess)
        rms = sol["view_rms"]
        bound = max(OUTLIER_FACTOR * float(np.median(rms)), OUTLIER_FLOOR_PX)
        worst = int(np.argmax(rms))
        if rms[worst] <= bound:
            break
        dropped[views[used[worst]].pose] = f"reprojection RMS {rms[worst]:.2f} px (outlier)"
        del used[worst]
        _enough(len(used), "views after dropping outliers")
    k = sol["intrinsics"]
    std = sol["std"]
    if (
        max(std["fx"] / k.fx, std["fy"] / k.fy) > MAX_STD_REL
        or max(std["cx"], std["cy"]) > MAX_STD_PX
    ):
        raise CalibrationRefused(
            f"the views do not determine the intrinsics well enough (standard deviations "
            f"{_round(std)}): add views with more tilt and the board nearer the image's edges"
        )
    return CameraFit(
        intrinsics=k,
        rms_px=sol["rms"],
        view_rms_px=[float(x) for x in rms],
        used=[views[i].pose for i in used],
        dropped=dropped,
        std=std,
        tilt_spread_deg=spread,
        residuals=sol["residuals"],
        points=[views[i].img for i in used],
    )


def _calibrate(
    views: list[BoardView], image_size: tuple[int, int], guess: Intrinsics
) -> dict[str, Any]:
    obj = [v.obj.reshape(-1, 1, 3) for v in views]
    img = [v.img.reshape(-1, 1, 2) for v in views]
    k0 = camera_matrix(guess)
    d0 = np.asarray(guess.dist, float).reshape(-1, 1)
    rms, k, d, rvecs, tvecs, std_in, _, view_err = cv2.calibrateCameraExtended(
        obj, img, image_size, k0, d0, flags=FLAGS, criteria=CRITERIA
    )
    d = np.asarray(d, float).reshape(-1)
    dist = (float(d[0]), float(d[1]), float(d[2]), float(d[3]), 0.0)
    intr = Intrinsics(
        width=image_size[0],
        height=image_size[1],
        fx=float(k[0, 0]),
        fy=float(k[1, 1]),
        cx=float(k[0, 2]),
        cy=float(k[1, 2]),
        dist=dist,
    )
    s = np.asarray(std_in, float).reshape(-1)
    residuals = []
    for o, i, rv, tv in zip(obj, img, rvecs, tvecs, strict=True):
        px, _ = cv2.projectPoints(o, rv, tv, k, d)
        residuals.append((px - i).reshape(-1, 2))
    return {
        "rms": float(rms),
        "intrinsics": intr,
        "view_rms": np.asarray(view_err, float).reshape(-1),
        "std": {
            "fx": float(s[0]),
            "fy": float(s[1]),
            "cx": float(s[2]),
            "cy": float(s[3]),
            "k1": float(s[4]),
            "k2": float(s[5]),
        },
        "residuals": residuals,
    }


def _enough(n: int, what: str) -> None:
    if n < MIN_VIEWS:
        raise CalibrationRefused(
            f"{n} {what}: at least {MIN_VIEWS} needed (the board must be seen from more poses)"
        )


def _round(std: dict[str, float]) -> dict[str, float]:
    return {k: float(f"{v:.3g}") for k, v in std.items()}
