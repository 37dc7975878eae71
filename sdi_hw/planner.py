"""The insertion planner: δ0, the window (θ_ℓ, θ_u), θ0, and the (θ, ψ) path of Fig. 7.

``plan(scenario)`` takes the scenario's δ0/θ0 when it gives them (the paper's Table I values)
and checks them, or chooses them (Section IV-C). The path is contact G (θ = 90°, ψ = 0) →
tilt to θ0 → regrasp to ψ = 90° − ε1 → tilt to θ = ε2 → tuck to θ = 0, each waypoint marked
in force closure and/or in quasistatic equilibrium (weight included, B sliding in regrasp).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from sdi_hw.config.task import Scenario
from sdi_hw.geometry import TaskFrame, se3
from sdi_hw.mechanics import primitives as prim
from sdi_hw.mechanics.bounds import Bounds, bounds_at, delta_range, theta_palm
from sdi_hw.mechanics.closure import force_closure
from sdi_hw.mechanics.contacts import ContactModel, contact_wrenches, pad_wrenches
from sdi_hw.mechanics.equilibrium import in_equilibrium

#: Step of the δ0 search (mm) when the planner chooses δ0 or suggests one.
DELTA_STEP_MM = 0.5
#: A fixed-opening tuck that would slide finger #1 along the part by more than this share of
#: δ0 is planned with the fingers opening instead (``primitives.tuck_sliding(fixed_grasp)``).
TUCK_MAX_A_SLIDE = 0.1


@dataclass(frozen=True)
class Waypoint:
    """One configuration along the path, with the gripper's planar pose."""

    primitive: str
    theta_deg: float
    psi_deg: float
    opening_mm: float
    force_closure: bool
    equilibrium: bool
    delta_mm: float
    tcp_xy_mm: tuple[float, float]
    tool_angle_deg: float


@dataclass
class Plan:
    """A plan for one scenario; ``feasible`` is False with a ``reason`` when none is safe."""

    scenario: str
    length_mm: float
    thickness_mm: float
    delta0_mm: float
    gamma: float
    theta_l_deg: float
    theta_u_deg: float
    theta0_deg: float
    eps1_deg: float
    eps2_deg: float
    psi_max_deg: float
    feasible: bool
    reason: str
    suggested_delta0_mm: float | None = None
    path: list[Waypoint] = field(default_factory=list)
    #: What the planner would have refused and was told to run anyway (``beyond_window``):
    #: θ0 outside its window, a path leaving equilibrium. Only a simulated cell runs such a
    #: plan (``sdi trials --beyond-window``; ``sdi_hw.cli.insertion`` refuses it on devices).
    overridden: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        """JSON-ready dict (the documented ``sdi plan --json`` object)."""
        d = asdict(self)
        d["path"] = [asdict(w) for w in self.path]
        return d

    def tcp_pose(self, waypoint: Waypoint, frame: TaskFrame) -> np.ndarray:
        """The TCP pose (4×4, metres) of a waypoint in the base frame of ``frame``.

        Tool frame: z along the fingers (palm → tips), x from finger #1 to finger #2, y = z × x.
        """
        phi = np.radians(waypoint.tool_angle_deg)
        f2 = np.array([np.cos(phi), np.sin(phi)])
        m2 = np.array([-f2[1], f2[0]])  # m = −R(ψ)n is f turned by +90°
        r_plane = frame.rotation
        z = r_plane[:, :2] @ f2
        x = r_plane[:, :2] @ m2
        y = np.cross(z, x)
        pos = frame.to_base(np.asarray(waypoint.tcp_xy_mm) / 1000.0)
        return se3(np.column_stack([x, y, z]), pos)


def _model(s: Scenario) -> ContactModel:
    f = s.friction
    return ContactModel(f.mu_a, f.mu_b, f.mu_g, s.part.thickness_mm / s.part.length_mm)


def _gravity(s: Scenario) -> tuple[float, float]:
    return (-1.0, 0.0) if s.hole.orientation == "vertical" else (0.0, -1.0)


def _window(s: Scenario, delta: float) -> Bounds:
    f, g, part = s.friction, s.gripper, s.part
    palm = theta_palm(
        part.length_mm,
        delta,
        part.thickness_mm,
        g.palm_above_tips_mm,
        g.max_opening_mm / 2 + g.finger_thickness_mm,
        s.hole.depth_mm,
    )
    return bounds_at(
        delta,
        part.length_mm,
        part.thickness_mm,
        g.rho_mm,
        ContactModel(f.mu_a, f.mu_b, f.mu_g),
        palm_floor_deg=palm,
    )


def _search_delta(s: Scenario, lo: float, hi: float, margin: float) -> Bounds | None:
    """The largest δ0 in [lo, hi] whose window holds θ0 with the margin."""
    for delta in np.arange(hi, lo - 1e-9, -DELTA_STEP_MM):
        b = _window(s, float(delta))
        if b.holds(margin):
            return b
    return None


def _mark(s: Scenario, states: list[prim.GripperState], primitive: str) -> list[Waypoint]:
    l = s.part.length_mm
    th = np.array([st.theta for st in states])
    ps = np.array([st.psi for st in states])
    gm = np.array([st.delta_mm / l for st in states])
    model = _model(s)
    w = contact_wrenches(gm, th, ps, model)
    if primitive == "tilt":  # ψ = 0: the pads lie flat on the part (a line contact each)
        w = np.concatenate([w, pad_wrenches(gm, th, model)], axis=-2)
    fc = force_closure(w)
    eq = fc | in_equilibrium(
        gm, th, ps, model, gravity=_gravity(s), b_sliding=primitive == "regrasp"
    )
    return [
        Waypoint(
            primitive=primitive,
            theta_deg=round(float(np.degrees(st.theta)), 4),
            psi_deg=round(float(np.degrees(st.psi)), 4),
            opening_mm=round(st.opening_mm, 4),
            force_closure=bool(f),
            equilibrium=bool(e),
            delta_mm=round(st.delta_mm, 4),
            tcp_xy_mm=(round(float(st.tcp[0]), 4), round(float(st.tcp[1]), 4)),
            tool_angle_deg=round(float(np.degrees(st.tool_angle)), 4),
        )
        for st, f, e in zip(states, fc, eq, strict=True)
    ]


def build_path(s: Scenario, delta0: float, theta0: float, resolution_deg: float) -> list[Waypoint]:
    """Waypoints of tilt → regrasp → tilt → tuck at the requested angular resolution."""
    geom = prim.PartGeometry(s.part.length_mm, s.part.thickness_mm, delta0)
    r = np.radians
    res = r(resolution_deg)
    psi_end = r(90.0 - s.plan.eps1_deg)
    t = geom.thickness_mm

    # An extrusion at G (container lid) is a lip, not a wall: once the part's upper corner is
    # above it (t cos θ > h) the end face rests on its top edge, G is h tan θ from it, not
    # t sin θ -- i.e. place with thickness min(t, h / cos θ). With t sin θ the tilt from
    # 15 to 3 deg pushed the lid 1.8 mm into a 3 mm lip (44 N on the simulated cell; 12 N so).
    lip = s.hole.lip_mm if s.hole.corner == "extrusion" else np.inf

    def placed(states: list[prim.GripperState]) -> list[prim.GripperState]:
        return [prim.place(st, min(t, lip / max(np.cos(st.theta), 1e-9))) for st in states]

    path = _mark(s, placed(prim.tilt(geom, r(90.0), r(theta0), 0.0, res)), "tilt")
    path += _mark(s, placed(prim.regrasp(geom, r(theta0), 0.0, psi_end, res)[1:]), "regrasp")
    path += _mark(
        s, placed(prim.tilt(geom, r(theta0), r(s.plan.eps2_deg), psi_end, res)[1:]), "tilt2"
    )
    start = prim.place(prim.state(geom, r(s.plan.eps2_deg), psi_end), t)
    # Finger #2 cannot go down beside the part's end where the pocket leaves it less room than
    # its thickness (dry cell: 56 - 49 = 7 mm for an 8 mm finger; it hit the far wall at
    # 150-290 N on the simulated cell): its tip ends above the rim instead, against the end
    # face of a part that stands proud of the rim (14 mm cell, 10 mm deep receptacle).
    room = s.hole.floor_mm - s.part.length_mm
    proud = t > s.hole.depth_mm + 1.0 and room < s.gripper.finger_thickness_mm
    end_height = (s.hole.depth_mm + 1.0) / t if proud else prim.TUCK_END_HEIGHT
    tuck = prim.tuck_sliding(
        geom, start, res, theta_end=r(s.plan.tuck_end_deg), end_height=end_height
    )
    # At a fixed opening finger #1 slides along the upper face towards the part's far end (δ
    # falls to about the opening). Its rubber drags the part's end off the corner wall on the
    # frictionless floor when that slide is a large share of δ0 (the lego: 15 → 11.5 mm; its
    # end 2 mm off the wall and 67 N at θ = 12° on the simulated cell): then the fingers open
    # instead, finger #1 staying where it holds the part (21 N).
    slide = delta0 - min(st.delta_mm for st in tuck)
    if slide > TUCK_MAX_A_SLIDE * delta0:
        tuck = prim.tuck_sliding(
            geom,
            start,
            res,
            theta_end=r(s.plan.tuck_end_deg),
            fixed_grasp=True,
            end_height=end_height,
        )
    path += _mark(s, tuck[1:], "tuck")
    return path


def plan(s: Scenario, resolution_deg: float = 1.0, *, beyond_window: bool = False) -> Plan:
    """Plan one insertion for a scenario (see the module docstring). ``beyond_window``: a θ0
    outside (θ_ℓ, θ_u) and a path leaving equilibrium are kept in ``overridden`` instead of
    making the plan infeasible (a sweep past the window, on the simulated cell only)."""
    overridden: list[str] = []
    beyond = overridden if beyond_window else None
    p, g = s.plan, s.gripper
    l, t = s.part.length_mm, s.part.thickness_mm
    psi_target = 90.0 - p.eps1_deg
    lo, hi = delta_range(l, t, g.max_opening_mm, psi_target)
    chosen = p.delta0_mm
    reasons: list[str] = []
    suggestion: float | None = None
    if chosen is None:
        found = _search_delta(s, lo, hi, p.margin_deg) if lo <= hi else None
        if found is None:
            b = _window(s, lo if lo <= hi else hi)
            chosen = b.delta0_mm
            reasons.append(
                f"no δ0 in [{lo:.1f}, {hi:.1f}] mm gives a θ0 window wider than 2 × "
                f"{p.margin_deg}° (at δ0 = {chosen:.1f} mm: θ_ℓ = {b.theta_l_deg:.1f}°, "
                f"θ_u = {b.theta_u_deg:.1f}°); more friction at A, B or G, or a smaller ρ is needed"
            )
        else:
            b = found
            chosen = b.delta0_mm
    else:
        b = _window(s, chosen)
    d_ab = float(np.hypot(chosen, t))
    if d_ab > g.max_opening_mm:
        reasons.append(
            f"d_AB = √(δ0² + t²) = {d_ab:.1f} mm exceeds the gripper's maximum opening "
            f"{g.max_opening_mm:.1f} mm: choose δ0 ≤ {hi:.1f} mm"
        )
    psi_max = float(np.degrees(prim.max_psi(chosen, t, g.max_opening_mm)))
    if psi_max + 1e-9 < psi_target:
        reasons.append(
            f"regrasp must reach ψ = 90° − ε1 = {psi_target:.1f}° but the largest attainable ψ "
            f"is {psi_max:.1f}° at δ0 = {chosen:.1f} mm (t = {t:.1f} mm): choose δ0 ≥ {lo:.1f} mm "
            f"or a larger ε1"
        )
    theta0 = p.theta0_deg
    if b.theta_u_deg <= b.theta_l_deg:
        reasons.append(
            f"θ_u = {b.theta_u_deg:.1f}° ≤ θ_ℓ = {b.theta_l_deg:.1f}° at δ0 = {chosen:.1f} mm "
            f"(γ = {b.gamma:.3f}): no θ0 both keeps force closure through regrasp and lets "
            f"finger #2 clear the floor and the palm the surface round the hole"
        )
    elif theta0 is None:
        theta0 = b.theta_l_deg + p.margin_deg
        if theta0 >= b.theta_u_deg - p.margin_deg:
            theta0 = 0.5 * (b.theta_l_deg + b.theta_u_deg)
    elif not b.theta_l_deg < theta0 < b.theta_u_deg:
        (reasons if beyond is None else beyond).append(
            f"θ0 = {theta0:.1f}° is outside (θ_ℓ, θ_u) = ({b.theta_l_deg:.1f}°, "
            f"{b.theta_u_deg:.1f}°) at δ0 = {chosen:.1f} mm"
        )
    if theta0 is None:
        theta0 = 0.5 * (b.theta_l_deg + b.theta_u_deg)
    if p.eps2_deg >= theta0:
        reasons.append(f"ε2 = {p.eps2_deg}° must be below θ0 = {theta0:.1f}°")
    if reasons:
        found = _search_delta(s, lo, hi, 0.0) if lo <= hi else None
        if found is not None:
            suggestion = found.delta0_mm
            reasons.append(f"δ0 = {suggestion:.1f} mm would give a window")
    path: list[Waypoint] = []
    if not reasons:
        path = build_path(s, chosen, theta0, resolution_deg)
        # Tuck is a push whose contacts all slide (the paper sets its start empirically): its
        # waypoints are marked but do not decide feasibility.
        bad = [w for w in path if w.primitive != "tuck" and not w.equilibrium]
        if bad:
            w = bad[0]
            (reasons if beyond is None else beyond).append(
                f"the path leaves equilibrium at {w.primitive} θ = {w.theta_deg:.1f}°, "
                f"ψ = {w.psi_deg:.1f}°"
            )
    return Plan(
        scenario=s.name,
        length_mm=l,
        thickness_mm=t,
        delta0_mm=round(float(chosen), 3),
        gamma=round(float(chosen) / l, 4),
        theta_l_deg=round(b.theta_l_deg, 3),
        theta_u_deg=round(b.theta_u_deg, 3),
        theta0_deg=round(float(theta0), 3),
        eps1_deg=p.eps1_deg,
        eps2_deg=p.eps2_deg,
        psi_max_deg=round(psi_max, 3),
        feasible=not reasons,
        reason="; ".join(reasons) if reasons else "ok",
        suggested_delta0_mm=suggestion,
        path=path,
        overridden=overridden,
    )
