"""The 2F's position → opening line from openings measured at several position counts:
``opening = open_mm − mm_per_count · count``, least squares, with the checks that say when
the openings cannot determine it (too few counts, too narrow a span, outliers)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sdi_hw.calibration.errors import CalibrationRefused

#: At least this many counts, spanning at least this many counts, after dropping outliers.
MIN_COUNTS = 3
MIN_SPAN_COUNTS = 100
#: An opening is an outlier when off the line by more than this many robust standard
#: deviations and this floor (mm).
OUTLIER_SIGMAS = 5.0
OUTLIER_FLOOR_MM = 0.15


@dataclass(frozen=True)
class StrokeFit:
    """The fitted line, each used count's residual (mm), what was dropped."""

    open_mm: float
    mm_per_count: float
    counts: list[int]
    residuals_mm: list[float]
    dropped: dict[int, str] = field(default_factory=dict)

    def opening_mm(self, count: float) -> float:
        return self.open_mm - self.mm_per_count * count

    def points(self, open_count: int, closed_count: int) -> list[tuple[int, float]]:
        """The line as the driver's stroke calibration: (count, mm) at the two end stops (the
        closed one may be below 0 mm: there the fingertips met before the stop)."""
        return [(c, round(self.opening_mm(c), 4)) for c in (open_count, closed_count)]

    def to_json(self) -> dict[str, Any]:
        r = np.asarray(self.residuals_mm)
        return {
            "gripper": {"open_mm": self.open_mm, "mm_per_count": self.mm_per_count},
            "stroke_residuals": {
                "counts": self.counts,
                "opening_mm": self.residuals_mm,
                "max_mm": float(np.abs(r).max()),
            },
            "counts_dropped": {str(k): v for k, v in self.dropped.items()},
        }


def fit_stroke(counts: Sequence[int], openings_mm: Sequence[float]) -> StrokeFit:
    """The line through (count, opening) pairs, outliers dropped (the module's docstring)."""
    c = [int(v) for v in counts]
    w = [float(v) for v in openings_mm]
    dropped: dict[int, str] = {}
    while True:
        _check(c)
        sol, resid = _line(c, w)
        worst = int(np.argmax(np.abs(resid)))
        if len(c) <= MIN_COUNTS:
            break
        # Judge the worst against the line through the others (a lone outlier drags a fit
        # of a few points towards itself).
        rest_c, rest_w = c[:worst] + c[worst + 1 :], w[:worst] + w[worst + 1 :]
        rest, rest_resid = _line(rest_c, rest_w)
        off = rest[0] - rest[1] * c[worst] - w[worst]
        sigma = float(np.sqrt(np.mean(rest_resid**2)))
        if abs(off) <= max(OUTLIER_SIGMAS * sigma, OUTLIER_FLOOR_MM):
            break
        dropped[c[worst]] = f"outlier: {off:+.3f} mm off the line through the others"
        del c[worst], w[worst]
    if sol[1] <= 0:
        raise CalibrationRefused(
            f"the openings grow with the count ({-sol[1]:.4f} mm per count): not a 2F's stroke"
        )
    return StrokeFit(float(sol[0]), float(sol[1]), c, [float(v) for v in resid], dropped)


def _line(c: list[int], w: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """(open_mm, mm_per_count) and the residuals (fitted minus measured, mm)."""
    design = np.column_stack([np.ones(len(c)), -np.asarray(c, float)])
    sol, *_ = np.linalg.lstsq(design, np.asarray(w), rcond=None)
    return sol, design @ sol - np.asarray(w)


def _check(counts: list[int]) -> None:
    if len(set(counts)) < MIN_COUNTS:
        raise CalibrationRefused(
            f"openings at {len(set(counts))} distinct counts: the line needs at least "
            f"{MIN_COUNTS} to check itself"
        )
    span = max(counts) - min(counts)
    if span < MIN_SPAN_COUNTS:
        raise CalibrationRefused(
            f"the counts span {span}: at least {MIN_SPAN_COUNTS} to fix the slope over the stroke"
        )
