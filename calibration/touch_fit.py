"""The fingertips' offset from the flange, and how far out they reach, from touch-offs on a
level surface: linear least squares, with the checks that say when the touches cannot
determine them.

The fingertips end in a flat rectangle: the two pads' bottom faces, centred on the TCP ``t``
(the flange frame), reaching ``a`` along the tool's x (the fingers' axis: half the opening
plus one pad's thickness) and ``b`` along its y (half a pad's width, known from the
fingers' drawing). With the flange at (R, p) in the base, the point of the rectangle that
touches a level surface at height ``d`` first is its lowest corner, so at contact

    p_z + R₂₀ t_x + R₂₁ t_y + R₂₂ t_z − |R₂₀| a − |R₂₁| b = d,

linear in (t, d, a). Tilts about the tool's x axis (R₂₀ = 0) give t_y (their sign) and,
from two tilt sizes, t_z and d; tilts about its y axis give t_x (their sign) and ``a`` (one
``a`` per gripper opening: ``group``). Every touch is fitted with its group's ``a``, those
tilted about x too: from a start not quite pointing down R₂₀ is small there but not zero,
and an ``a`` taken as nothing would move d by R₂₀ a (0.7 mm at 0.8° and a = 50 mm) and every
reach by twice that (tilts of 30°), with no residual to show it; so every group needs
touches tilted about y both ways. Every touch touches with an edge, so the surface's give at
the contact force is alike for all and goes into ``d``. The checks (``CalibrationRefused``,
naming what is missing): each unknown seen by tilts of both signs, a well-conditioned design,
and after dropping outlier touches still enough of them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sdi_hw.calibration.errors import CalibrationRefused

Array = NDArray[np.float64]

#: Largest condition number of the design (lengths in mm, so the columns are of order 1).
MAX_CONDITION = 200.0
#: A touch is an outlier when its residual exceeds this many robust standard deviations and
#: this floor (mm): a touch-off repeats to about 0.02 mm.
OUTLIER_SIGMAS = 5.0
OUTLIER_FLOOR_MM = 0.1
#: Tilts smaller than this (deg) count as untilted about that axis.
MIN_TILT_DEG = 5.0


@dataclass(frozen=True)
class Touch:
    """The flange's pose in the base at one contact (rotation 3×3, position m), which
    opening the fingers had (``group``: the gripper's position count; None for the TCP's
    touches), and the force that stopped the approach (N)."""

    r_base_flange: Array
    p_base_flange: Array
    group: int | None = None
    force_n: float = 0.0

    @property
    def tilt_xy(self) -> tuple[float, float]:
        """R₂₀ and R₂₁: how much the tool's x and y axes point down or up."""
        r = np.asarray(self.r_base_flange)
        return float(r[2, 0]), float(r[2, 1])


@dataclass(frozen=True)
class TouchFit:
    """The fitted TCP (m, flange frame), surface height (m, base), reach along x per group
    (m), each touch's residual (mm) and what was dropped."""

    tcp_m: tuple[float, float, float]
    surface_z_m: float
    reach_x_m: dict[int | None, float]
    residuals_mm: list[float]
    used: list[int]
    dropped: dict[int, str] = field(default_factory=dict)
    condition: float = 0.0
    stderr_tcp_mm: tuple[float, ...] = ()

    def to_json(self) -> dict[str, Any]:
        r = np.asarray(self.residuals_mm)
        return {
            "tcp_m": list(self.tcp_m),
            "surface_z_m": self.surface_z_m,
            "reach_x_m": {str(k): v for k, v in self.reach_x_m.items()},
            "residuals": {
                "touch_mm": self.residuals_mm,
                "rms_mm": float(np.sqrt(np.mean(r**2))) if r.size else 0.0,
                "max_mm": float(np.abs(r).max()) if r.size else 0.0,
            },
            "stderr_tcp_mm": list(self.stderr_tcp_mm),
            "touches_used": len(self.used),
            "touches_dropped": {str(k): v for k, v in self.dropped.items()},
            "condition": self.condition,
        }


def fit_touches(
    touches: Sequence[Touch],
    b: float,
    *,
    known_tcp_z_m: float | None = None,
) -> TouchFit:
    """Fit t, d and one reach ``a`` per group to ``touches`` (the module's docstring);
    ``b`` is the fingertips' half width (m). ``known_tcp_z_m``: t_z is taken as given (the gripper's
    procedure, with the TCP calibrated), and d then needs only tilts about x of one size."""
    used = list(range(len(touches)))
    dropped: dict[int, str] = {}
    while True:
        x, resid, cond, stderr, groups = _solve([touches[i] for i in used], b, known_tcp_z_m)
        worst = int(np.argmax(np.abs(resid)))
        off = _left_out(touches, used, worst, b, known_tcp_z_m)
        if off is None:
            break
        dropped[used[worst]] = f"outlier: {off:+.3f} mm off the fit of the others"
        del used[worst]
    t_z = known_tcp_z_m * 1000 if known_tcp_z_m is not None else x[2]
    return TouchFit(
        tcp_m=(x[0] / 1000, x[1] / 1000, float(t_z) / 1000),
        surface_z_m=float(x[3]) / 1000,
        reach_x_m={g: float(x[4 + k]) / 1000 for k, g in enumerate(groups)},
        residuals_mm=[float(v) for v in resid],
        used=used,
        dropped=dropped,
        condition=cond,
        stderr_tcp_mm=stderr,
    )


def _left_out(
    touches: Sequence[Touch], used: list[int], worst: int, b: float, tz: float | None
) -> float | None:
    """How far (mm) touch ``used[worst]`` is off the fit of the others, if that makes it an
    outlier (None: it is not, or the others cannot be fitted without it)."""
    rest = used[:worst] + used[worst + 1 :]
    try:
        x, resid, _, _, groups = _solve([touches[i] for i in rest], b, tz)
    except CalibrationRefused:
        return None
    one = touches[used[worst]]
    r20, r21 = one.tilt_xy
    r22 = float(np.asarray(one.r_base_flange)[2, 2])
    t_z = tz * 1000 if tz is not None else x[2]
    reach = x[4 + groups.index(one.group)] if one.group in groups else 0.0
    model = r20 * x[0] + r21 * x[1] + r22 * t_z - x[3] - abs(r20) * reach
    off = float(model + one.p_base_flange[2] * 1000 - abs(r21) * b * 1000)
    sigma = float(np.sqrt(np.mean(resid**2)))
    return off if abs(off) > max(OUTLIER_SIGMAS * sigma, OUTLIER_FLOOR_MM) else None


def _solve(
    touches: Sequence[Touch], b_m: float, known_tz_m: float | None
) -> tuple[Array, Array, float, tuple[float, ...], list[int | None]]:
    _check_coverage(touches, known_tz_m is not None)
    groups = sorted({t.group for t in touches}, key=str)
    rows, rhs = [], []
    for t in touches:
        r20, r21 = t.tilt_xy
        r22 = float(np.asarray(t.r_base_flange)[2, 2])
        a_cols = [-abs(r20) if t.group == g else 0.0 for g in groups]
        y = -t.p_base_flange[2] * 1000 + abs(r21) * b_m * 1000
        if known_tz_m is None:
            rows.append([r20, r21, r22, -1.0, *a_cols])
        else:
            rows.append([r20, r21, 0.0, -1.0, *a_cols])
            y -= r22 * known_tz_m * 1000
        rhs.append(y)
    design, target = np.asarray(rows), np.asarray(rhs)
    if known_tz_m is not None:
        design = np.delete(design, 2, axis=1)
    n_unknown = design.shape[1]
    if len(touches) <= n_unknown:
        raise CalibrationRefused(
            f"{len(touches)} touches for {n_unknown} unknowns: the fit needs more touches "
            "than unknowns to check itself"
        )
    cond = float(np.linalg.cond(design))
    if not np.isfinite(cond) or cond > MAX_CONDITION:
        raise CalibrationRefused(
            f"the touches cannot separate the TCP from the surface height (condition number "
            f"{cond:.3g} > {MAX_CONDITION:.0f}): tilt about both tool axes, both ways, with "
            "two tilt sizes about x"
        )
    sol, *_ = np.linalg.lstsq(design, target, rcond=None)
    resid = design @ sol - target
    dof = len(touches) - n_unknown
    sigma2 = float(resid @ resid) / dof
    cov = sigma2 * np.linalg.inv(design.T @ design)
    se = np.sqrt(np.diag(cov))
    if known_tz_m is not None:
        sol = np.insert(sol, 2, 0.0)
        se = np.insert(se, 2, 0.0)
    return sol, resid, cond, (float(se[0]), float(se[1]), float(se[2])), groups


def _min_tilt() -> float:
    return float(np.sin(np.radians(MIN_TILT_DEG)))


def _check_coverage(touches: Sequence[Touch], tz_known: bool) -> None:
    """Each axis tilted both ways (and about x in two sizes unless t_z is known)."""
    s = _min_tilt()
    about_x = [t.tilt_xy[1] for t in touches if abs(t.tilt_xy[1]) > s]
    if not (any(v > 0 for v in about_x) and any(v < 0 for v in about_x)):
        raise CalibrationRefused(
            "no touches tilted both ways about the tool's x axis: t_y and the surface height "
            "are not determined"
        )
    tilted_y = {t.group for t in touches if abs(t.tilt_xy[0]) > s}
    if not tilted_y:
        raise CalibrationRefused(
            "no touches tilted about the tool's y axis: t_x and the fingers' reach are not "
            "determined"
        )
    for g in sorted({t.group for t in touches}, key=str):
        about_y = [t.tilt_xy[0] for t in touches if t.group == g and abs(t.tilt_xy[0]) > s]
        if not (any(v > 0 for v in about_y) and any(v < 0 for v in about_y)):
            where = "" if g is None else f" at count {g}"
            raise CalibrationRefused(
                f"no touches tilted both ways about the tool's y axis{where}: t_x and the "
                "fingers' reach are not determined"
            )
    if not tz_known:
        sizes = sorted({round(abs(v), 2) for v in about_x})
        if len(sizes) < 2 or sizes[-1] - sizes[0] < 0.1:
            raise CalibrationRefused(
                "the tilts about the tool's x axis are all of one size: t_z and the surface "
                "height are not separable (tilt by two sizes at least 6 deg apart)"
            )
