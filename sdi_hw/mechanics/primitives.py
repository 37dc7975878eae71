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

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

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


def corner_offset(theta: float, thickness_mm: float) -> Array:
    """Where the model's G (the tip of the part's lower face) sits in the hole-corner frame.

    The part's end stays against the corner wall: its upper-face corner G + t·n touches the
    wall when G is t·sin θ along the floor from it. For a thin part G is the corner itself.
    """
    return np.array([thickness_mm * np.sin(theta), 0.0])


def place(st: GripperState, thickness_mm: float) -> GripperState:
    """A model-frame state moved into the hole-corner frame (see :func:`corner_offset`)."""
    off = corner_offset(st.theta, thickness_mm)
    return replace(
        st,
        finger1_tip=st.finger1_tip + off,
        finger2_tip=st.finger2_tip + off,
        tcp=st.tcp + off,
        contact_b=st.contact_b + off,
    )


def tuck(
    geom: PartGeometry,
    start: GripperState,
    res: float,
    max_turn: float = np.pi / 2,
    theta_end: float = 0.0,
) -> list[GripperState]:
    """Rotate the gripper about finger #2's tip, at a fixed opening, until θ reaches
    ``theta_end`` (0 by default: the part flat on the floor).

    ``start`` is a placed state (hole-corner frame, :func:`place`). Finger #1's tip pushes the
    part down about its end (against the corner wall), sliding along the upper face. Turning
    about a fixed tip would also swing finger #2's face into the part's upper end B (by up to
    2 mm for the card): a rigid part cannot give way there, so the tip backs off along the
    fingers' normal just enough that B slides down finger #2's face towards the tip (the
    paper: "contact B slides towards the tip of finger #2"). The turn's direction is the one
    that lowers θ.
    """
    l, t = geom.length_mm, geom.thickness_mm
    pivot = start.finger2_tip.copy()
    d = start.opening_mm

    def root(fun, hi: float) -> float | None:
        """The largest root of ``fun`` in [0, hi]."""
        grid = np.linspace(hi, 0.0, 48)
        vals = [fun(x) for x in grid]
        for k in range(len(grid) - 1):
            if vals[k] == 0:
                return float(grid[k])
            if np.sign(vals[k]) != np.sign(vals[k + 1]):
                return float(brentq(fun, grid[k + 1], grid[k], xtol=1e-13))
        return None

    def at(phi: float, theta_hi: float) -> GripperState | None:
        f = np.array([np.cos(phi), np.sin(phi)])
        m = np.array([-f[1], f[0]])  # from finger #1 towards finger #2

        def geometry(theta: float) -> tuple[Array, Array, Array, Array]:
            u = np.array([np.cos(theta), np.sin(theta)])
            n = np.array([-np.sin(theta), np.cos(theta)])
            end = corner_offset(theta, t)
            b = end + l * u
            tip2 = pivot + max(0.0, float((b - pivot) @ m)) * m  # back off so B stays outside
            return n, end, b, tip2

        def on_face(theta: float) -> float:
            n, end, _, tip2 = geometry(theta)
            return float(n @ (tip2 - d * m - end) - t)

        theta = root(on_face, theta_hi)
        if theta is None:
            return None
        _, end, b, tip2 = geometry(theta)
        tip1 = tip2 - d * m
        u = np.array([np.cos(theta), np.sin(theta)])
        return GripperState(
            theta=theta,
            psi=float((phi - theta - np.pi) % (2 * np.pi)),
            delta_mm=l - float((tip1 - end) @ u),
            opening_mm=d,
            finger1_tip=tip1,
            finger2_tip=tip2,
            tcp=tip2 - 0.5 * d * m,
            tool_angle=phi,
            contact_b=b,
        )

    probe = at(start.tool_angle - 1e-3, start.theta + 1e-6)
    sign = -1.0 if probe is not None and probe.theta < start.theta else 1.0
    out = [start]
    beta = 0.0
    while beta < max_turn:
        beta = min(beta + res, max_turn)
        st = at(start.tool_angle + sign * beta, out[-1].theta + 1e-6)
        if st is None or st.theta <= theta_end + 1e-9:
            # the last step: bisect for the turn that lands on θ = 0
            lo, hi = beta - res, beta
            for _ in range(50):
                mid = 0.5 * (lo + hi)
                sm = at(start.tool_angle + sign * mid, out[-1].theta + 1e-6)
                if sm is not None and sm.theta > theta_end + 1e-9:
                    lo = mid
                else:
                    hi = mid
            final = at(start.tool_angle + sign * lo, out[-1].theta + 1e-6)
            if final is None:
                break
            out.append(
                replace(final, theta=0.0) if theta_end == 0 and final.theta < 1e-6 else final
            )
            return out
        out.append(st)
    raise ValueError(
        f"tuck cannot bring θ to 0 (stopped at θ = {np.degrees(out[-1].theta):.1f}° after a "
        f"{np.degrees(beta):.0f}° turn of the gripper)"
    )


#: Where the part's end comes to rest in the tuck, in thicknesses above the floor (the default
#: of ``tuck_sliding``; a part standing proud of the rim ends higher, see the planner).
TUCK_END_HEIGHT = 0.5


def tuck_sliding(
    geom: PartGeometry,
    start: GripperState,
    res: float,
    theta_end: float = 0.0,
    end_height: float = TUCK_END_HEIGHT,
    fixed_grasp: bool = False,
) -> list[GripperState]:
    """The tuck of Section IV-D as the paper states its outcome: θ → ``theta_end`` while
    contact B slides down finger #2's face to its tip (at a fixed opening by default).

    Rotating rigidly about finger #2's tip cannot bring B to the tip: the tip stays where it
    was (B is ``s0`` up its face at the start), the part's end swings under it, and for a short
    part B ends past the tip with finger #2 standing on the part's upper face (the lego: ψ
    118.6° at θ = 1°, both fingers pressing the part into the floor). Here each step keeps
    both contacts and moves them as the paper says: with k = (θ − θ_end)/(θ_start − θ_end)
    going 1 → 0, the contact point on finger #2 is ``k·s0`` from its tip, and on the part it
    rises from the lower corner of the end (height 0) to ``end_height``·t up its end face
    (finger #2's tip ends against the end face, clear of the floor). ψ follows from finger
    #1's tip staying on the upper face: d cos ψ − s sin ψ = t − h.

    At the fixed opening finger #1 slides towards the part's far end (δ = d sin ψ + s cos ψ
    falls to about d). ``fixed_grasp``: finger #1's tip stays where it holds the part (δ0,
    rubber sticking, as in the regrasp) and the fingers open instead, d from
    δ0 = d sin ψ + s cos ψ; only B slides.

    ``start`` is a placed state (hole-corner frame, :func:`place`); the states returned are
    placed too (the part's end against the corner wall).
    """
    l, t = geom.length_mm, geom.thickness_mm
    d = start.opening_mm
    th0, ps0 = start.theta, start.psi
    delta0 = start.delta_mm
    s0 = delta0 * np.cos(ps0) - t * np.sin(ps0)  # B's distance from finger #2's tip
    if s0 < 0:
        raise ValueError("tuck: contact B is already past finger #2's tip at the start")
    out = [start]
    for theta in _steps(th0, theta_end, res)[1:]:
        k = (theta - theta_end) / (th0 - theta_end) if th0 != theta_end else 0.0
        s = k * s0
        h = (1.0 - k) * end_height * t
        if fixed_grasp:
            # A stays where it is on the part (δ0), the fingers open as B slides:
            # δ = d sin ψ + s cos ψ and t − h = d cos ψ − s sin ψ.
            r = float(np.hypot(t - h, delta0))
            psi = float(np.arctan2(delta0, t - h) - np.arcsin(np.clip(s / r, -1.0, 1.0)))
            d = float(np.hypot(delta0 - s * np.cos(psi), t - h + s * np.sin(psi)))
        else:
            r = float(np.hypot(d, s))
            psi = float(np.arccos(np.clip((t - h) / r, -1.0, 1.0)) - np.arctan2(s, d))
        u = np.array([np.cos(theta), np.sin(theta)])
        n = np.array([-np.sin(theta), np.cos(theta)])
        c, sn = np.cos(psi), np.sin(psi)
        rot = np.array([[c, -sn], [sn, c]])
        f = rot @ (-u)
        m = -(rot @ n)
        off = corner_offset(theta, t)
        b = l * u + h * n  # where finger #2 touches the part's end
        tip2 = b + s * f
        tip1 = tip2 - d * m
        out.append(
            GripperState(
                theta=float(theta),
                psi=psi,
                delta_mm=l - float(tip1 @ u),
                opening_mm=d,
                finger1_tip=tip1 + off,
                finger2_tip=tip2 + off,
                tcp=tip2 - 0.5 * d * m + off,
                tool_angle=float(np.arctan2(f[1], f[0])),
                contact_b=b + off,
            )
        )
    return out
