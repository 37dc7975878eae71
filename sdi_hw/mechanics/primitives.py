"""Kinematics of the three primitives in the task plane (Section IV-B, IV-D; Figs. 4 and 6).

Units: millimetres and radians. Geometry as in :mod:`sdi_hw.mechanics.contacts`: G at the
origin, the part's lower face from G at angle θ, thickness t, length ℓ; A = (ℓ − δ)u + t·n is
finger #1's tip on the upper face; B = ℓu is the part's upper end on finger #2's face. The
fingers point along f = R(ψ)(−u); m = −R(ψ)n points from finger #1 to finger #2; the opening
is d(ψ) = δ sin ψ + t cos ψ; finger #2's tip is A + d·m; the TCP is the midpoint of the
fingertips, A + (d/2)·m. The planar tool angle φ is the direction of f.

- **tilt**: everything rotates about G (θ changes; ψ and d do not).
- **regrasp**: the gripper rotates about A while the fingers open as d(ψ) (θ and A fixed).
- **tuck**: the gripper rotates rigidly about finger #2's tip at a fixed opening; finger #1
  pushes the part down, θ → 0, its tip sliding along the upper face.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PartGeometry:
    """The part and grasp: length ℓ, thickness t and the grasp distance δ (mm)."""

    length_mm: float
    thickness_mm: float
    delta_mm: float


@dataclass(frozen=True)
class GripperState:
    """The gripper in the task plane for one configuration (mm, rad)."""

    theta: float
    psi: float
    delta_mm: float
    opening_mm: float
    finger1_tip: Array
    finger2_tip: Array
    tcp: Array
    tool_angle: float  # direction of f (palm → fingertips), rad ccw from +x
    contact_b: Array


def opening(delta_mm: float, thickness_mm: float, psi: float | Array) -> float | Array:
    """Finger opening d(ψ) = δ sin ψ + t cos ψ during regrasp (t at ψ = 0, peak √(δ²+t²))."""
    return delta_mm * np.sin(psi) + thickness_mm * np.cos(psi)


def max_psi(delta_mm: float, thickness_mm: float, max_opening_mm: float) -> float:
    """Largest ψ (rad) regrasp can reach.

    Two limits: the part's upper corner B stays on finger #2's face only while
    δ cos ψ ≥ t sin ψ, i.e. ψ ≤ atan(δ/t) (90° for a thin part) — where d peaks at
    d_AB = √(δ² + t²); and the opening cannot exceed the gripper's maximum.
    """
    geometric = np.pi / 2 if thickness_mm <= 0 else float(np.arctan2(delta_mm, thickness_mm))
    d_ab = float(np.hypot(delta_mm, thickness_mm))
    if max_opening_mm >= d_ab:
        return geometric
    if max_opening_mm < thickness_mm:
        return 0.0
    beta = float(np.arctan2(thickness_mm, delta_mm))
    return min(geometric, float(np.arcsin(max_opening_mm / d_ab)) - beta)


def state(geom: PartGeometry, theta: float, psi: float) -> GripperState:
    """The gripper's planar pose for configuration (θ, ψ) with the grasp at δ."""
    l, t, dl = geom.length_mm, geom.thickness_mm, geom.delta_mm
    u = np.array([np.cos(theta), np.sin(theta)])
    n = np.array([-np.sin(theta), np.cos(theta)])
    c, s = np.cos(psi), np.sin(psi)
    rot = np.array([[c, -s], [s, c]])
    f = rot @ (-u)
    m = -(rot @ n)
    a = (l - dl) * u + t * n
    d = float(opening(dl, t, psi))
    tip2 = a + d * m
    return GripperState(
        theta=theta,
        psi=psi,
        delta_mm=dl,
        opening_mm=d,
        finger1_tip=a,
        finger2_tip=tip2,
        tcp=a + 0.5 * d * m,
        tool_angle=float(np.arctan2(f[1], f[0])),
        contact_b=l * u,
    )


def _steps(start: float, stop: float, resolution: float) -> Array:
    n = max(1, int(np.ceil(abs(stop - start) / resolution)))
    return np.linspace(start, stop, n + 1)


def tilt(
    geom: PartGeometry, theta_from: float, theta_to: float, psi: float, res: float
) -> list[GripperState]:
    """Rotate the gripper-part system about G from θ_from to θ_to (ψ, d fixed)."""
    return [state(geom, th, psi) for th in _steps(theta_from, theta_to, res)]


def regrasp(
    geom: PartGeometry, theta: float, psi_from: float, psi_to: float, res: float
) -> list[GripperState]:
    """Rotate the gripper about A from ψ_from to ψ_to, opening the fingers as d(ψ)."""
    return [state(geom, theta, ps) for ps in _steps(psi_from, psi_to, res)]


def tuck(
    geom: PartGeometry, start: GripperState, res: float, max_turn: float = np.pi / 2
) -> list[GripperState]:
    """Rotate the gripper about finger #2's tip at a fixed opening until θ reaches 0.

    Finger #1's tip stays on the part's upper face (sliding along it), which fixes θ for each
    turn β of the gripper: with the tip at radius r and angle α about G, r·sin(α − θ) = t.
    The direction of the turn is the one that lowers θ.
    """
    t = geom.thickness_mm
    pivot = start.finger2_tip
    rel = start.finger1_tip - pivot
    tcp_rel = start.tcp - pivot

    def at(beta: float) -> GripperState | None:
        c, s = np.cos(beta), np.sin(beta)
        rot = np.array([[c, -s], [s, c]])
        tip1 = pivot + rot @ rel
        r = float(np.hypot(*tip1))
        if r <= t:
            return None
        theta = float(np.arctan2(tip1[1], tip1[0]) - np.arcsin(t / r))
        phi = start.tool_angle + beta
        psi = float((phi - theta - np.pi) % (2 * np.pi))
        u = np.array([np.cos(theta), np.sin(theta)])
        delta = geom.length_mm - float(tip1 @ u)
        return GripperState(
            theta=theta,
            psi=psi,
            delta_mm=delta,
            opening_mm=start.opening_mm,
            finger1_tip=tip1,
            finger2_tip=pivot.copy(),
            tcp=pivot + rot @ tcp_rel,
            tool_angle=phi,
            contact_b=geom.length_mm * u,
        )

    probe = at(-1e-3)
    sign = -1.0 if probe is not None and probe.theta < start.theta else 1.0
    # Find the turn that brings θ to 0 by bisection, then sample it at the resolution.
    lo, hi = 0.0, max_turn
    end = at(sign * hi)
    if end is None or end.theta > 0:
        raise ValueError("tuck cannot bring θ to 0 within a quarter turn of the gripper")
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        st = at(sign * mid)
        if st is not None and st.theta > 0:
            lo = mid
        else:
            hi = mid
    out = []
    for beta in _steps(0.0, hi, res):
        st = at(sign * beta)
        if st is not None:
            out.append(st)
    return out
