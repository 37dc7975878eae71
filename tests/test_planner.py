"""The planner: Table I presets, refusals with reasons, chosen parameters, base-frame poses."""

from __future__ import annotations

import numpy as np
import pytest

from sdi_hw.config import load_scenario, scenario_names
from sdi_hw.geometry import TaskFrame
from sdi_hw.planner import plan


@pytest.mark.parametrize("name", scenario_names())
def test_every_table_i_preset_is_feasible_with_the_papers_values(name: str) -> None:
    s = load_scenario(name)
    p = plan(s)
    assert p.feasible, p.reason
    assert p.delta0_mm == s.plan.delta0_mm and p.theta0_deg == s.plan.theta0_deg
    assert p.theta_l_deg < p.theta0_deg < p.theta_u_deg
    prims = [w.primitive for w in p.path]
    assert prims[0] == "tilt" and prims[-1] == "tuck"
    assert [k for k in dict.fromkeys(prims)] == ["tilt", "regrasp", "tilt2", "tuck"]
    first, last = p.path[0], p.path[-1]
    assert (first.theta_deg, first.psi_deg) == (90.0, 0.0)
    assert last.theta_deg == pytest.approx(s.plan.tuck_end_deg, abs=1e-6)
    regrasp = [w for w in p.path if w.primitive == "regrasp"]
    assert regrasp[-1].psi_deg == pytest.approx(90.0 - s.plan.eps1_deg)
    assert all(w.equilibrium for w in p.path if w.primitive != "tuck")


def test_planner_chooses_delta0_and_theta0_inside_the_window() -> None:
    s = load_scenario("card", {"plan": {"delta0_mm": None, "theta0_deg": None}})
    p = plan(s)
    assert p.feasible, p.reason
    m = s.plan.margin_deg
    assert p.theta_l_deg + m <= p.theta0_deg + 1e-9 <= p.theta_u_deg - m + 1e-9
    assert np.hypot(p.delta0_mm, s.part.thickness_mm) <= s.gripper.max_opening_mm


def test_theta0_outside_the_window_is_refused_with_the_bounds() -> None:
    p = plan(load_scenario("card", {"plan": {"theta0_deg": 80}}))
    assert not p.feasible and not p.path
    assert "θ0 = 80.0° is outside (θ_ℓ, θ_u) = (27.0°, 50.2°)" in p.reason


def test_no_window_says_why_and_which_delta0_would_work() -> None:
    p = plan(
        load_scenario("card", {"friction": {"mu_a": 0.05, "mu_b": 0.05}, "plan": {"delta0_mm": 80}})
    )
    assert not p.feasible
    assert "θ_u = 3.2° ≤ θ_ℓ = 40.0°" in p.reason
    assert p.suggested_delta0_mm is not None and p.suggested_delta0_mm < 80
    assert f"δ0 = {p.suggested_delta0_mm:.1f} mm would give a window" in p.reason
    # and the suggestion really does give a window
    q = plan(
        load_scenario(
            "card",
            {
                "friction": {"mu_a": 0.05, "mu_b": 0.05},
                "plan": {"delta0_mm": p.suggested_delta0_mm, "theta0_deg": None},
            },
        )
    )
    assert q.theta_u_deg > q.theta_l_deg


def test_fingers_that_cannot_open_to_d_ab_are_refused() -> None:
    p = plan(load_scenario("drycell", {"gripper": {"max_opening_mm": 22}}))
    assert not p.feasible and "exceeds the gripper's maximum opening 22.0 mm" in p.reason


def test_unreachable_regrasp_target_is_refused() -> None:
    # dry cell: t = 14 mm, δ0 = 20 mm → ψ ≤ atan(20/14) = 55°; ε1 = 10° asks for 80°
    p = plan(load_scenario("drycell", {"plan": {"eps1_deg": 10}}))
    assert not p.feasible and "largest attainable ψ is 55.0°" in p.reason


@pytest.mark.parametrize(
    "frame",
    [
        TaskFrame.level([0.5, 0.1, 0.02], 0.4),
        TaskFrame.vertical([0.3, 0.6, 0.4], [0.0, -1.0, 0.0]),
    ],
)
def test_tcp_poses_in_the_base_frame(frame: TaskFrame) -> None:
    p = plan(load_scenario("card"))
    tilt = [w for w in p.path if w.primitive == "tilt"]
    poses = np.array([p.tcp_pose(w, frame) for w in tilt])
    for t in poses:
        assert np.allclose(t[:3, :3] @ t[:3, :3].T, np.eye(3), atol=1e-9)
        assert np.linalg.det(t[:3, :3]) == pytest.approx(1.0)
        # the tool's y axis is the plane normal: motion stays in the task plane
        assert abs(abs(t[:3, 1] @ frame.normal) - 1) < 1e-9
    # tilt turns about the part's lower end, which stays t·sin θ from the corner wall
    ends = np.array([frame.to_base([0.005 * np.sin(np.radians(w.theta_deg)), 0.0]) for w in tilt])
    radii = np.linalg.norm(poses[:, :3, 3] - ends, axis=1)
    assert np.allclose(radii, radii[0])
    # at θ = 90°, ψ = 0 the fingers point straight down the corner wall, towards the floor,
    # and finger #2 (x: from finger #1 to finger #2) is on the hole's side, finger #1 the wall's
    assert np.allclose(poses[0][:3, 2], -frame.wall_dir, atol=1e-9)
    assert np.allclose(poses[0][:3, 0], frame.floor_dir, atol=1e-9)
    # and the TCP is midway between the pads: half the card's thickness from the wall
    assert frame.to_plane(poses[0][:3, 3])[0] == pytest.approx(0.0025)


def test_lego_tuck_keeps_finger1_on_the_part_and_opens_the_card_tuck_does_not() -> None:
    # At a fixed opening finger #1 would slide 3.5 mm of the lego's δ0 = 15 mm towards its far
    # end (its rubber dragging the block off the corner wall): the planner opens the fingers.
    lego = plan(load_scenario("lego"))
    tuck = [w for w in lego.path if w.primitive == "tuck"]
    assert all(w.delta_mm == pytest.approx(lego.delta0_mm, abs=1e-3) for w in tuck)
    assert tuck[-1].opening_mm > tuck[0].opening_mm + 3.0
    assert 80.0 < tuck[-1].psi_deg < 90.0  # B at finger #2's tip, not past it (was 118.6°)
    card = plan(load_scenario("card"))
    openings = {w.opening_mm for w in card.path if w.primitive == "tuck"}
    assert len(openings) == 1


def test_the_palm_raises_the_lower_bound_where_it_reaches_the_rim_first() -> None:
    """θ_ℓ is where the palm's edge on finger #2's side, the face nearest the tips, is at the
    surface round the hole (the hole's depth above the floor at G): checked against its height
    computed point by point. The expedited card (δ0 = 20 mm): 23.1°, where finger #2's fan
    alone gives asin(20/85) = 13.6° (issue 18's θ0 sweep: 0/5 at 20°, the tilt driving the
    palm into the rim)."""
    from sdi_hw.mechanics.bounds import theta_palm

    sc = load_scenario("expedited")
    g, part = sc.gripper, sc.part
    w = g.max_opening_mm / 2 + g.finger_thickness_mm
    th = theta_palm(
        part.length_mm, 20.0, part.thickness_mm, g.palm_above_tips_mm, w, sc.hole.depth_mm
    )
    t = np.radians(th)
    along = part.length_mm - 20.0 + g.palm_above_tips_mm
    height = along * np.sin(t) - (w - part.thickness_mm / 2) * np.cos(t)
    assert height == pytest.approx(sc.hole.depth_mm, abs=1e-9)
    p = plan(sc)
    assert p.delta0_mm == 20.0 and p.theta_l_deg == pytest.approx(th, abs=1e-3)
    assert 23.0 < p.theta_l_deg < 23.3 and np.degrees(np.arcsin(20 / 85)) < 13.7
    # Below it the planner refuses θ0 = 20° (the sweep runs it only past the window).
    q = plan(load_scenario("expedited", {"plan": {"theta0_deg": 20}}))
    assert not q.feasible and "θ0 = 20.0° is outside (θ_ℓ, θ_u) = (23.1°," in q.reason
