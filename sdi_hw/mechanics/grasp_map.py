"""The map of force-closure grasps over (γ, θ, ψ) — the paper's Fig. 3 — and its boundary.

For each γ, the grasps form the region under a curve θ_max(ψ) in the θψ-plane. ``theta_max``
finds that boundary by vectorised bisection in θ (exact to ``tol``, independent of any grid);
``grasp_map`` evaluates the test on the full grid, as the paper does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sdi_hw.mechanics.closure import force_closure
from sdi_hw.mechanics.contacts import ContactModel, contact_wrenches

Array = NDArray[np.float64]

#: The paper's grid: 1° steps over 0–90° (cell centres, 90 values) and γ = 0.1 … 0.9.
PAPER_GAMMAS = tuple(round(0.1 * k, 1) for k in range(1, 10))
PAPER_ANGLES_DEG = np.arange(0.5, 90.0, 1.0)


@dataclass(frozen=True)
class GraspMap:
    """Force closure on a grid: ``closure[g, i, j]`` for gammas[g], thetas[i], psis[j] (deg)."""

    gammas: Array
    thetas_deg: Array
    psis_deg: Array
    closure: NDArray[np.bool_]
    model: ContactModel

    def boundary(self, tol_deg: float = 0.01) -> Array:
        """θ_max(ψ) for each γ (deg), shape (len(gammas), len(psis))."""
        return np.stack(
            [theta_max(g, self.psis_deg, self.model, tol_deg=tol_deg) for g in self.gammas]
        )


def grasp_map(
    gammas: ArrayLike = PAPER_GAMMAS,
    thetas_deg: ArrayLike = PAPER_ANGLES_DEG,
    psis_deg: ArrayLike | None = None,
    model: ContactModel = ContactModel(),
) -> GraspMap:
    """Evaluate force closure on the whole grid in one vectorised call."""
    g = np.asarray(gammas, float)
    th = np.asarray(thetas_deg, float)
    ps = th if psis_deg is None else np.asarray(psis_deg, float)
    gg, tt, pp = np.meshgrid(g, np.radians(th), np.radians(ps), indexing="ij")
    closure = force_closure(contact_wrenches(gg, tt, pp, model))
    return GraspMap(g, th, ps, closure, model)


def theta_max(
    gamma: float,
    psis_deg: ArrayLike,
    model: ContactModel = ContactModel(),
    *,
    tol_deg: float = 0.01,
    b_sliding: bool = False,
) -> Array:
    """Largest θ (deg) below which every configuration (γ, θ, ψ) is in force closure.

    Bisection on θ ∈ (0, 90) for every ψ at once. Returns 0 where even the smallest θ fails.
    """
    ps = np.radians(np.atleast_1d(np.asarray(psis_deg, float)))
    lo = np.full(ps.shape, 1e-3)
    hi = np.full(ps.shape, 90.0)
    ok_lo = force_closure(contact_wrenches(gamma, np.radians(lo), ps, model, b_sliding=b_sliding))
    ok_hi = force_closure(contact_wrenches(gamma, np.radians(hi), ps, model, b_sliding=b_sliding))
    while (hi - lo).max() > tol_deg:
        mid = 0.5 * (lo + hi)
        ok = force_closure(contact_wrenches(gamma, np.radians(mid), ps, model, b_sliding=b_sliding))
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    out = np.where(ok_lo, lo, 0.0)
    return np.where(ok_hi, 90.0, out)
