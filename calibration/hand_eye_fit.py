"""The camera's optical frame in the flange frame from views of a fixed board: the AX = XB
problem, solved by ``cv2.calibrateHandEye`` with each of its methods, the best kept and
refined on the reprojection error, with the checks that say when the views cannot fix it.

Each view gives the flange in base F_i (the arm) and the board in the camera B_i (its
corners and the file's intrinsics, ``cv2.solvePnP``); the board lies still, so
F_i · X · B_i is the same board pose W for every i. Each method's X is scored by how far the
W_i it gives scatter (RMS of their positions about the mean, mm, and of their rotations,
deg); the best-scored one (position first) seeds a least-squares fit of X and W to every
corner's reprojection (px), the measurement itself, which PnP's depth noise does not
trouble. The checks (``CalibrationRefused``): at least ``MIN_VIEWS`` views; the flange's
rotations between views large (``MIN_TURN_DEG``) and about at least two distinct axes
(``MIN_AXIS_SPREAD_DEG``: rotations about one axis leave X's translation along it free); a
view whose reprojection RMS is over ``OUTLIER_FACTOR`` times the median (and above
``OUTLIER_FLOOR_PX``) is dropped and the fit redone, refused if fewer than ``MIN_VIEWS``
remain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from sdi_hw.calibration.board_detect import BoardView, board_pose, reprojection
from sdi_hw.calibration.errors import CalibrationRefused
from sdi_hw.config.camera import Intrinsics
from sdi_hw.geometry import Array, invert, matrix_to_pose, se3

#: The issue asks for at least 10 poses.
MIN_VIEWS = 10
MIN_TURN_DEG = 20.0
MIN_AXIS_SPREAD_DEG = 5.0
OUTLIER_FACTOR = 4.0
OUTLIER_FLOOR_PX = 0.5
METHODS = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}


@dataclass(frozen=True)
class HandEyeFit:
    """X (the camera in the flange, 4×4), how each method scored, the refined fit's
    residuals, which views were used and which dropped."""

    t_flange_cam: Array
    method: str
    methods: dict[str, dict[str, float]]
    rms_px: float
    view_rms_px: list[float]
    board_scatter: dict[str, float]
    used: list[int]
    dropped: dict[int, str]
    turn_deg: float
    axis_spread_deg: float
    #: Per used view: the board's position in base (m) from that view alone, for the plot.
    board_positions: list[Array] = field(repr=False, default_factory=list)

    @property
    def cam_in_flange(self) -> list[float]:
        return [float(v) for v in matrix_to_pose(self.t_flange_cam)]

    def to_json(self) -> dict[str, Any]:
        return {
            "cam_in_flange": self.cam_in_flange,
            "residuals": {
                "rms_px": self.rms_px,
                "view_rms_px": self.view_rms_px,
                "board_position_rms_mm": self.board_scatter["position_rms_mm"],
                "board_rotation_rms_deg": self.board_scatter["rotation_rms_deg"],
            },
            "method": self.method,
            "methods": self.methods,
            "views_used": [k + 1 for k in self.used],
            "views_dropped": {str(k + 1): why for k, why in self.dropped.items()},
            "turn_deg": self.turn_deg,
            "axis_spread_deg": self.axis_spread_deg,
        }


def rotation_spread(flanges: list[Array]) -> tuple[float, float]:
    """The largest rotation between two flange poses (deg), and how far from one axis the
    rotations between them are (deg: the second-largest principal spread of their rotation
    vectors)."""
    vecs = [
        Rotation.from_matrix(a[:3, :3].T @ b[:3, :3]).as_rotvec()
        for i, a in enumerate(flanges)
        for b in flanges[i + 1 :]
    ]
    if not vecs:
        return 0.0, 0.0
    v = np.array(vecs)
    turn = math.degrees(float(np.linalg.norm(v, axis=1).max()))
    sing = np.linalg.svd(v, compute_uv=False) / math.sqrt(len(v))
    return turn, math.degrees(float(sing[1])) if len(sing) > 1 else 0.0


def fit_hand_eye(views: list[BoardView], intr: Intrinsics) -> HandEyeFit:
    """X from ``views`` (the module's docstring) with the camera's intrinsics ``intr``."""
    _enough(len(views), "views with the board found")
    turn, axes = rotation_spread([v.t_base_flange for v in views])
    if turn < MIN_TURN_DEG or axes < MIN_AXIS_SPREAD_DEG:
        raise CalibrationRefused(
            f"the flange turns at most {turn:.1f} deg between views (at least "
            f"{MIN_TURN_DEG:.0f} needed) about axes spread {axes:.1f} deg (at least "
            f"{MIN_AXIS_SPREAD_DEG:.0f}): views this alike cannot fix the camera's mount"
        )
    used = list(range(len(views)))
    dropped: dict[int, str] = {}
    while True:
        sub = [views[i] for i in used]
        pnp = [board_pose(v.obj, v.img, intr) for v in sub]
        scores = {name: _score(sub, pnp, _solve(sub, pnp, m)) for name, m in METHODS.items()}
        best = min(scores, key=lambda n: (scores[n]["position_rms_mm"], n))
        x, w, view_rms = _refine(sub, intr, scores[best]["x"], scores[best]["w"])
        bound = max(OUTLIER_FACTOR * float(np.median(view_rms)), OUTLIER_FLOOR_PX)
        worst = int(np.argmax(view_rms))
        if view_rms[worst] <= bound:
            break
        dropped[sub[worst].pose] = f"reprojection RMS {view_rms[worst]:.2f} px (outlier)"
        del used[worst]
        _enough(len(used), "views after dropping outliers")
    refined = _score(sub, pnp, x)
    all_px = np.concatenate([reprojection(v.obj, v.img, _cam_board(v, x, w), intr) for v in sub])
    return HandEyeFit(
        t_flange_cam=x,
        method=f"{best}, refined",
        methods={
            n: {k: float(v) for k, v in s.items() if k.endswith(("mm", "deg"))}
            for n, s in scores.items()
        },
        rms_px=float(np.sqrt(np.mean(np.sum(all_px**2, axis=1)))),
        view_rms_px=[float(r) for r in view_rms],
        board_scatter={
            "position_rms_mm": float(refined["position_rms_mm"]),
            "rotation_rms_deg": float(refined["rotation_rms_deg"]),
        },
        used=[v.pose for v in sub],
        dropped=dropped,
        turn_deg=turn,
        axis_spread_deg=axes,
        board_positions=[(v.t_base_flange @ x @ b)[:3, 3] for v, b in zip(sub, pnp, strict=True)],
    )


def _solve(views: list[BoardView], pnp: list[Array], method: int) -> Array:
    r, t = cv2.calibrateHandEye(
        [v.t_base_flange[:3, :3] for v in views],
        [v.t_base_flange[:3, 3] for v in views],
        [b[:3, :3] for b in pnp],
        [b[:3, 3] for b in pnp],
        method=method,
    )
    return se3(np.asarray(r, float), np.asarray(t, float).reshape(3))


def _score(views: list[BoardView], pnp: list[Array], x: Array) -> dict[str, Any]:
    """How far the board poses F_i · X · B_i scatter; their mean as W."""
    ws = [v.t_base_flange @ x @ b for v, b in zip(views, pnp, strict=True)]
    pos = np.array([w[:3, 3] for w in ws])
    mean_r = Rotation.from_matrix(np.array([w[:3, :3] for w in ws])).mean()
    dev = [(mean_r.inv() * Rotation.from_matrix(w[:3, :3])).magnitude() for w in ws]
    mean_t = pos.mean(axis=0)
    return {
        "x": x,
        "w": se3(mean_r.as_matrix(), mean_t),
        "position_rms_mm": 1000 * float(np.sqrt(np.mean(np.sum((pos - mean_t) ** 2, axis=1)))),
        "rotation_rms_deg": math.degrees(float(np.sqrt(np.mean(np.square(dev))))),
    }


def _refine(
    views: list[BoardView], intr: Intrinsics, x0: Array, w0: Array
) -> tuple[Array, Array, list[float]]:
    """X and W minimising every corner's reprojection error (px)."""

    def unpack(p: np.ndarray) -> tuple[Array, Array]:
        x = se3(Rotation.from_rotvec(p[:3]).as_matrix(), p[3:6])
        w = se3(Rotation.from_rotvec(p[6:9]).as_matrix(), p[9:12])
        return x, w

    def residuals(p: np.ndarray) -> np.ndarray:
        x, w = unpack(p)
        return np.concatenate(
            [reprojection(v.obj, v.img, _cam_board(v, x, w), intr).ravel() for v in views]
        )

    p0 = np.concatenate(
        [
            Rotation.from_matrix(x0[:3, :3]).as_rotvec(),
            x0[:3, 3],
            Rotation.from_matrix(w0[:3, :3]).as_rotvec(),
            w0[:3, 3],
        ]
    )
    sol = least_squares(residuals, p0, method="lm", x_scale="jac")
    x, w = unpack(sol.x)
    view_rms = [
        float(
            np.sqrt(
                np.mean(np.sum(reprojection(v.obj, v.img, _cam_board(v, x, w), intr) ** 2, axis=1))
            )
        )
        for v in views
    ]
    return x, w, view_rms


def _cam_board(view: BoardView, x: Array, w: Array) -> Array:
    """The board in the camera for this view, given X and W: (F · X)⁻¹ · W."""
    return invert(view.t_base_flange @ x) @ w


def _enough(n: int, what: str) -> None:
    if n < MIN_VIEWS:
        raise CalibrationRefused(
            f"{n} {what}: at least {MIN_VIEWS} needed (the board must be seen from more poses)"
        )
