"""A simulated cell's hidden truth: the values a real cell's calibration would have to find.

``sdi sim --perturb SEED`` draws every calibrated quantity of the cell away from its nominal
value, each uniformly in its range (issue 15), from ``SEED`` alone (the noise ``--seed`` is
another generator), and every fake then emits the truth on the wire: the webcam renders
with the true intrinsics, distortion and mount, the FT 300 reports the true wrench plus the
true bias (the payload below it weighs and sits where drawn), the fingertips are where the
true TCP offset puts them, the 2F's opening follows the true position → opening line. The
cell file ``--config-out`` writes keeps the nominal values; ``--truth-out`` writes
:meth:`CellTruth.to_json`, which only tests and benches read.

Frames and units (the truth file's): ``cam_in_flange`` the camera's optical frame (OpenCV:
z forward, x right, y down) in the flange frame, [x, y, z, rx, ry, rz] in m and rad (rotation
vector); the FT 300's bias [fx, fy, fz, tx, ty, tz] (N, N·m) and the payload's centre of mass
(m) in the FT 300's own frame (in the simulated cell it is the flange's); ``tcp_m`` the
fingertips' midpoint in the flange frame; the 2F's opening at position count c is
``open_mm - mm_per_count * c`` (mm).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from sdi_hw.config import Scenario
from sdi_hw.config.camera import Intrinsics
from sdi_hw.config.robotiq import GRIPPER_MODELS, GripperModelSpec
from sdi_hw.config.ur import NOMINAL_TCP
from sdi_hw.fakes.world.base import Array
from sdi_hw.fakes.world.contact import ContactParams
from sdi_hw.fakes.world.scene import CellLayout, nominal_tool_cog
from sdi_hw.geometry import matrix_to_pose, se3

#: Half-widths of the uniform draws (issue 15). Camera mount: each translation axis (m) and
#: each rotation-vector component of the turn applied to the nominal mount (rad).
CAM_SHIFT_M = 0.005
CAM_TURN_RAD = float(np.radians(3.0))
#: Intrinsics: focal lengths (relative), principal point (px), distortion k1, k2, p1, p2
#: (k3 stays 0: "mild" distortion, up to about 35 px at a 1080p frame's corners).
FOCAL_REL = 0.03
PRINCIPAL_PX = 15.0
DIST_HALF = (0.05, 0.02, 0.001, 0.001, 0.0)
#: FT 300 bias: force (N) and torque (N·m) per axis, around zero.
BIAS_N = 5.0
BIAS_NM = 0.2
#: The payload below the sensor: mass (relative) and centre of mass per axis (m).
PAYLOAD_REL = 0.15
COG_SHIFT_M = 0.010
#: Fingertip offset from the flange, per axis (m).
TCP_SHIFT_M = 0.002
#: The 2F's line: opening at count 0 (mm) and slope (relative).
OPEN_SHIFT_MM = 1.0
SLOPE_REL = 0.03


@dataclass(frozen=True)
class Nominal:
    """The nominal cell: what ``--config-out`` writes and the draw is centred on."""

    t_flange_cam: Array
    intrinsics: Intrinsics
    payload_kg: float
    cog_m: tuple[float, float, float]
    tcp_m: tuple[float, float, float]
    open_mm: float
    mm_per_count: float


def nominal_of(
    scenario: Scenario, layout: CellLayout, intrinsics: Intrinsics, params: ContactParams
) -> Nominal:
    """The nominal values of a simulated cell built from these (``fakes.cell.SimCell``)."""
    grip = scenario.gripper
    open_mm, slope = nominal_line(GRIPPER_MODELS[grip.model])
    return Nominal(
        t_flange_cam=np.asarray(layout.cam_in_flange, float),
        intrinsics=intrinsics,
        payload_kg=grip.mass_kg,
        cog_m=nominal_tool_cog(scenario, params),
        tcp_m=(NOMINAL_TCP[0], NOMINAL_TCP[1], NOMINAL_TCP[2]),
        open_mm=open_mm,
        mm_per_count=slope,
    )


def nominal_line(spec: GripperModelSpec) -> tuple[float, float]:
    """The 2F model's nominal line (opening at count 0 in mm, mm per count): linear between
    its open and closed end stops (``GripperModelSpec.nominal_stroke``)."""
    (c0, w0), (c1, w1) = spec.nominal_stroke()
    slope = (w0 - w1) / (c1 - c0)
    return w0 + slope * c0, slope


@dataclass(frozen=True)
class CellTruth:
    """One draw of the cell's true values (frames and units: the module's docstring)."""

    seed: int
    t_flange_cam: Array
    intrinsics: Intrinsics
    ft_bias: tuple[float, float, float, float, float, float]
    payload_kg: float
    cog_m: tuple[float, float, float]
    tcp_m: tuple[float, float, float]
    open_mm: float
    mm_per_count: float

    def layout(self, base: CellLayout) -> CellLayout:
        """``base`` with the true camera mount, fingertips and payload (what the world builds
        its tool from)."""
        return replace(
            base,
            cam_in_flange=self.t_flange_cam,
            tcp_in_flange_m=self.tcp_m,
            payload_kg=self.payload_kg,
            payload_cog_m=self.cog_m,
        )

    def to_json(self) -> dict[str, Any]:
        """The truth file, in issue 15's shape (plus the image size and the seed)."""
        k = self.intrinsics
        return {
            "seed": self.seed,
            "cam_in_flange": [float(v) for v in matrix_to_pose(self.t_flange_cam)],
            "camera": {
                "fx": k.fx,
                "fy": k.fy,
                "cx": k.cx,
                "cy": k.cy,
                "dist": list(k.dist),
                "image": [k.width, k.height],
            },
            "ft300": {
                "bias": list(self.ft_bias),
                "payload_kg": self.payload_kg,
                "cog_m": list(self.cog_m),
            },
            "tcp_m": list(self.tcp_m),
            "gripper": {"open_mm": self.open_mm, "mm_per_count": self.mm_per_count},
        }


def draw_truth(seed: int, nominal: Nominal) -> CellTruth:
    """Every true value, uniform in its range around ``nominal``, from ``seed`` alone (the
    same seed gives the same cell; the draws come in a fixed order)."""
    rng = np.random.default_rng([15, int(seed)])

    def u(half: float | np.ndarray, n: int | None = None) -> Any:
        return rng.uniform(-1.0, 1.0, n) * half

    shift = u(CAM_SHIFT_M, 3)
    turn = Rotation.from_rotvec(u(CAM_TURN_RAD, 3)).as_matrix()
    nom = nominal.t_flange_cam
    t_flange_cam = se3(nom[:3, :3] @ turn, nom[:3, 3] + shift)
    k = nominal.intrinsics
    fx, fy = np.array([k.fx, k.fy]) * (1.0 + u(FOCAL_REL, 2))
    cx, cy = np.array([k.cx, k.cy]) + u(PRINCIPAL_PX, 2)
    dist = np.asarray(k.dist) + u(np.asarray(DIST_HALF), 5)
    intrinsics = Intrinsics(
        width=k.width,
        height=k.height,
        fx=float(fx),
        fy=float(fy),
        cx=float(cx),
        cy=float(cy),
        dist=_five(dist),
    )
    bias = np.concatenate([u(BIAS_N, 3), u(BIAS_NM, 3)])
    mass = nominal.payload_kg * (1.0 + float(u(PAYLOAD_REL)))
    cog = np.asarray(nominal.cog_m) + u(COG_SHIFT_M, 3)
    tcp = np.asarray(nominal.tcp_m) + u(TCP_SHIFT_M, 3)
    open_mm = nominal.open_mm + float(u(OPEN_SHIFT_MM))
    slope = nominal.mm_per_count * (1.0 + float(u(SLOPE_REL)))
    return CellTruth(
        seed=int(seed),
        t_flange_cam=t_flange_cam,
        intrinsics=intrinsics,
        ft_bias=_six(bias),
        payload_kg=mass,
        cog_m=_three(cog),
        tcp_m=_three(tcp),
        open_mm=open_mm,
        mm_per_count=slope,
    )


def _three(v: Any) -> tuple[float, float, float]:
    a, b, c = (float(x) for x in v)
    return a, b, c


def _five(v: Any) -> tuple[float, float, float, float, float]:
    a, b, c, d, e = (float(x) for x in v)
    return a, b, c, d, e


def _six(v: Any) -> tuple[float, float, float, float, float, float]:
    a, b, c, d, e, f = (float(x) for x in v)
    return a, b, c, d, e, f
