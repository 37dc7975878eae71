"""Bounds on the initial configuration (Section IV-C): θ_u, θ_ℓ, and the choice of δ0 and θ0.

- θ_u(γ): the largest θ0 from which regrasp (ψ from 0 to 90°) stays in force closure: the
  minimum over ψ of the boundary θ_max(ψ) of the grasp map.
- θ_ℓ: the smallest θ0 for which the fan swept by finger #2 during regrasp (radius ρ about the
  part's upper end, from the part's direction round to its normal) clears the hole floor. The
  fan's lowest point is ρ below the upper end, so θ_ℓ = asin(ρ/ℓ). The gripper's palm must
  clear the surface round the hole too, at the end of the tilt (``theta_palm``): with a short
  part held near its end the palm's edge on finger #2's side reaches the rim before finger
  #2's fan reaches the floor (the expedited card at δ0 = 20 mm: 23°, against the fan's 13.6°;
  below it the tilt drove the palm into the rim, a 150 N protective stop, issue 18's θ0 sweep).
- δ0: the fingers must be able to open to d_AB = √(δ0² + t²), and the regrasp target
  ψ = 90° − ε1 must be reachable (ψ ≤ atan(δ0/t)); inside that range, a smaller δ0 enlarges
  the set of grasps (the paper's remark), so the planner takes the largest δ0 whose window
  (θ_ℓ, θ_u) still holds θ0 with the margin on both sides.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sdi_hw.mechanics.contacts import ContactModel
from sdi_hw.mechanics.grasp_map import theta_max

#: ψ samples used for θ_u (0.25° steps over the whole regrasp).
PSI_SAMPLES_DEG = np.linspace(0.0, 90.0, 361)


def theta_upper(gamma: float, model: ContactModel, psi_end_deg: float = 90.0) -> float:
    """θ_u (deg): regrasp from ψ = 0 to ``psi_end_deg`` stays in force closure below it."""
    ps = PSI_SAMPLES_DEG[PSI_SAMPLES_DEG <= psi_end_deg]
    return float(theta_max(gamma, ps, model, tol_deg=0.005).min())


def theta_lower(length_mm: float, rho_mm: float) -> float:
    """θ_ℓ (deg): finger #2's fan of radius ρ clears the floor; 90° if the part is too short."""
    if rho_mm >= length_mm:
        return 90.0
    return float(np.degrees(np.arcsin(rho_mm / length_mm)))


def theta_palm(
    length_mm: float,
    delta0_mm: float,
    thickness_mm: float,
    palm_above_tips_mm: float,
    palm_half_width_mm: float,
    surface_mm: float,
) -> float:
    """The smallest θ (deg, ψ = 0) at which the palm's lower edge clears the surface round the
    hole, ``surface_mm`` above the floor at G (the hole's depth).

    In the task plane the fingertips' midpoint is ℓ − δ0 from G along the part, t/2 off its
    lower face; the palm's face nearest the tips is ``palm_above_tips_mm`` further from G, and
    its edge on finger #2's side (under the part) ``palm_half_width_mm`` from the midpoint
    across the part. Its height over the floor, a·sin θ − b·cos θ with a = ℓ − δ0 + p and
    b = w − t/2, is r·sin(θ − φ) (r = √(a² + b²), φ = atan2(b, a))."""
    a = length_mm - delta0_mm + palm_above_tips_mm
    b = palm_half_width_mm - thickness_mm / 2
    r = float(np.hypot(a, b))
    if surface_mm >= r:
        return 90.0
    return float(np.degrees(np.arctan2(b, a) + np.arcsin(surface_mm / r)))


@dataclass(frozen=True)
class Bounds:
    """The window for θ0 at one δ0."""

    delta0_mm: float
    gamma: float
    theta_l_deg: float
    theta_u_deg: float

    def holds(self, margin_deg: float) -> bool:
        return self.theta_u_deg - self.theta_l_deg > 2 * margin_deg


def bounds_at(
    delta0_mm: float,
    length_mm: float,
    thickness_mm: float,
    rho_mm: float,
    model: ContactModel,
    palm_floor_deg: float = 0.0,
) -> Bounds:
    """θ_ℓ and θ_u for a grasp at δ0 (thickness enters the contact model as τ = t/ℓ);
    θ_ℓ is at least ``palm_floor_deg`` (``theta_palm`` at this δ0)."""
    gamma = delta0_mm / length_mm
    m = ContactModel(model.mu_a, model.mu_b, model.mu_g, thickness_mm / length_mm)
    lower = max(theta_lower(length_mm, rho_mm), palm_floor_deg)
    return Bounds(delta0_mm, gamma, lower, theta_upper(gamma, m))


def delta_range(
    length_mm: float, thickness_mm: float, max_opening_mm: float, psi_target_deg: float
) -> tuple[float, float]:
    """(δ_min, δ_max) in mm: ψ target reachable, fingers able to open to d_AB, δ < ℓ."""
    psi = np.radians(psi_target_deg)
    lo = 0.0 if thickness_mm <= 0 else thickness_mm * float(np.tan(psi))
    lo = max(lo, 0.02 * length_mm)
    hi_open = float(np.sqrt(max(max_opening_mm**2 - thickness_mm**2, 0.0)))
    hi = min(hi_open, 0.95 * length_mm)
    return lo, hi
