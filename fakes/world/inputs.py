"""Checks on what the fakes command the world (a flange pose, a finger opening): a malformed
command raises :class:`WorldInputError` and the world keeps the last good one."""

from __future__ import annotations

import math

import numpy as np

from sdi_hw.fakes.world.base import Array
from sdi_hw.fakes.world.errors import WorldInputError

#: A commanded flange pose whose rotation is this far from orthonormal is rejected.
ROTATION_TOL = 1e-6


def check_pose(t: Array) -> Array:
    """A copy of ``t`` if it is a finite 4×4 rigid transform, else :class:`WorldInputError`."""
    a = np.asarray(t, dtype=float)
    if a.shape != (4, 4):
        raise WorldInputError(f"flange pose must be a 4x4 matrix, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise WorldInputError("flange pose has non-finite entries")
    # Checked on floats: this runs every cycle of the arm's 500 Hz controller, where a numpy
    # call on a 3×3 costs more than the arithmetic (|RᵀR − I|max, det R, last row 0 0 0 1).
    (x0, y0, z0, _), (x1, y1, z1, _), (x2, y2, z2, _), last = a.tolist()
    ortho = max(
        abs(x0 * x0 + x1 * x1 + x2 * x2 - 1.0),
        abs(y0 * y0 + y1 * y1 + y2 * y2 - 1.0),
        abs(z0 * z0 + z1 * z1 + z2 * z2 - 1.0),
        abs(x0 * y0 + x1 * y1 + x2 * y2),
        abs(x0 * z0 + x1 * z1 + x2 * z2),
        abs(y0 * z0 + y1 * z1 + y2 * z2),
    )
    det = x0 * (y1 * z2 - z1 * y2) - y0 * (x1 * z2 - z1 * x2) + z0 * (x1 * y2 - y1 * x2)
    if ortho > ROTATION_TOL or det < 0 or last != [0.0, 0.0, 0.0, 1.0]:
        raise WorldInputError("flange pose is not a rigid transform (rotation not orthonormal)")
    return a.copy()


def check_opening(opening_m: float) -> float:
    """``opening_m`` as a float if it is finite, else :class:`WorldInputError`."""
    o = float(opening_m)
    if not math.isfinite(o):
        raise WorldInputError(f"finger opening must be finite, got {opening_m!r}")
    return o
