"""Primitive kinematics: the identities of tilt, regrasp and tuck."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from sdi_hw.mechanics import primitives as prim

R = np.radians


@pytest.mark.parametrize("t", [0.0, 5.0, 14.0])
def test_opening_at_psi_zero_equals_thickness(t: float) -> None:
    g = prim.PartGeometry(85.0, t, 30.0)
    assert prim.state(g, R(40), 0.0).opening_mm == pytest.approx(t)


def test_thin_part_opening_is_delta_sin_psi() -> None:
    psi = np.linspace(0, np.pi / 2, 20)
    assert np.allclose(prim.opening(40.0, 0.0, psi), 40.0 * np.sin(psi))


def test_thick_part_opening_peaks_at_d_ab() -> None:
    delta, t = 20.0, 14.0
    psi = np.linspace(0, np.pi / 2, 100001)
    d = prim.opening(delta, t, psi)
    assert d.max() == pytest.approx(np.hypot(delta, t), rel=1e-9)
    assert psi[d.argmax()] == pytest.approx(np.arctan2(delta, t), abs=1e-4)


def test_max_psi_is_atan_delta_over_t_or_the_opening_limit() -> None:
    assert prim.max_psi(40.0, 0.0, 85.0) == pytest.approx(np.pi / 2)
    assert prim.max_psi(20.0, 14.0, 85.0) == pytest.approx(np.arctan2(20.0, 14.0))
    # the fingers cannot open to d_AB: ψ stops where d(ψ) reaches the opening
    psi = prim.max_psi(20.0, 14.0, 20.0)
    assert prim.opening(20.0, 14.0, psi) == pytest.approx(20.0)
    assert prim.max_psi(20.0, 14.0, 10.0) == 0.0


def test_regrasp_keeps_a_and_theta_fixed() -> None:
    g = prim.PartGeometry(85.0, 5.0, 40.0)
    states = prim.regrasp(g, R(30), 0.0, R(70), R(1))
    a = np.array([s.finger1_tip for s in states])
    assert np.allclose(a, a[0], atol=1e-9)
    assert all(s.theta == pytest.approx(R(30)) for s in states)
    # finger #2's face passes through B all along (B = the part's upper corner)
    for s in states:
        f = np.array([np.cos(s.tool_angle), np.sin(s.tool_angle)])
        v = s.contact_b - s.finger2_tip
        assert abs(v[0] * f[1] - v[1] * f[0]) < 1e-9


def test_tilt_rotates_rigidly_about_g() -> None:
    g = prim.PartGeometry(85.0, 5.0, 40.0)
    states = prim.tilt(g, R(90), R(30), R(15), R(1))
    for name in ("finger1_tip", "finger2_tip", "tcp", "contact_b"):
        radii = [np.linalg.norm(getattr(s, name)) for s in states]
        assert np.allclose(radii, radii[0]), name  # G = origin stays the centre
    turn = [s.tool_angle - s.theta for s in states]
    assert np.allclose(turn, turn[0])  # the gripper turns with the part
    assert all(s.opening_mm == pytest.approx(states[0].opening_mm) for s in states)


def test_tcp_is_midway_between_the_fingertips() -> None:
    s = prim.state(prim.PartGeometry(85.0, 5.0, 40.0), R(25), R(50))
    assert np.allclose(s.tcp, 0.5 * (s.finger1_tip + s.finger2_tip))
    assert np.linalg.norm(s.finger2_tip - s.finger1_tip) == pytest.approx(s.opening_mm)


def test_tuck_turns_about_finger2_tip_down_to_theta_zero() -> None:
    g = prim.PartGeometry(85.0, 5.0, 40.0)
    start = prim.place(prim.state(g, R(10), R(70)), g.thickness_mm)
    states = prim.tuck(g, start, R(1))
    assert len(states) > 8
    thetas = [s.theta for s in states]
    assert thetas[0] == pytest.approx(R(10)) and thetas[-1] == pytest.approx(0.0, abs=1e-6)
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(thetas))
    assert np.degrees(states[-1].psi) == pytest.approx(90.0, abs=3.0)
    for s in states:
        f = np.array([np.cos(s.tool_angle), np.sin(s.tool_angle)])
        m = np.array([-f[1], f[0]])
        # finger #2's tip only backs off along the fingers' normal, by a few millimetres
        off = s.finger2_tip - start.finger2_tip
        assert np.linalg.norm(off) < 3.0
        # the part's upper end is never inside finger #2
        assert (s.contact_b - s.finger2_tip) @ m <= 1e-9
        # finger #1's tip stays on the upper face of the part, whose end is at the wall
        n = np.array([-np.sin(s.theta), np.cos(s.theta)])
        end = prim.corner_offset(s.theta, g.thickness_mm)
        assert (s.finger1_tip - end) @ n == pytest.approx(g.thickness_mm, abs=1e-6)
        assert s.opening_mm == pytest.approx(start.opening_mm)


def test_placing_puts_the_parts_end_against_the_corner_wall() -> None:
    g = prim.PartGeometry(49.0, 14.0, 20.0)
    for theta in (R(90), R(45), R(10)):
        st = prim.place(prim.state(g, theta, 0.0), g.thickness_mm)
        end = st.contact_b - g.length_mm * np.array([np.cos(theta), np.sin(theta)])
        upper_corner = end + g.thickness_mm * np.array([-np.sin(theta), np.cos(theta)])
        assert upper_corner[0] == pytest.approx(0.0, abs=1e-9)  # touching the wall x = 0
        assert end[1] == pytest.approx(0.0)  # lower-face tip on the floor


def _tuck_checks(g: prim.PartGeometry, states: list[prim.GripperState]) -> None:
    thetas = [s.theta for s in states]
    assert all(b < a for a, b in itertools.pairwise(thetas))
    for s in states:
        f = np.array([np.cos(s.tool_angle), np.sin(s.tool_angle)])
        m = np.array([-f[1], f[0]])
        n = np.array([-np.sin(s.theta), np.cos(s.theta)])
        end = prim.corner_offset(s.theta, g.thickness_mm)
        # finger #1's tip on the upper face, the fingers apart by the opening
        assert (s.finger1_tip - end) @ n == pytest.approx(g.thickness_mm, abs=1e-6)
        assert np.linalg.norm(s.finger2_tip - s.finger1_tip) == pytest.approx(s.opening_mm)
        # B on finger #2's face (not inside it), between its tip and its palm
        assert (s.contact_b - s.finger2_tip) @ m == pytest.approx(0.0, abs=1e-6)
        assert (s.contact_b - s.finger2_tip) @ (-f) >= -1e-9
    last = states[-1]
    # B ends at finger #2's tip, up the part's end face: the tip clear of the floor
    assert np.linalg.norm(last.contact_b - last.finger2_tip) == pytest.approx(0.0, abs=1e-6)
    assert last.finger2_tip[1] > 0.0
    assert np.degrees(last.psi) < 90.0


def test_tuck_sliding_brings_b_to_finger2s_tip_at_a_fixed_opening() -> None:
    # The lego's tuck: rigidly about finger #2's tip it ended at ψ = 118.6° with B past the
    # tip (142 N on the simulated cell); sliding B down the face it ends below 90°.
    g = prim.PartGeometry(48.0, 3.0, 15.0)
    start = prim.place(prim.state(g, R(20), R(38)), g.thickness_mm)
    states = prim.tuck_sliding(g, start, R(1), theta_end=R(1))
    assert states[-1].theta == pytest.approx(R(1))
    _tuck_checks(g, states)
    assert all(s.opening_mm == pytest.approx(start.opening_mm) for s in states)
    # finger #1 slides towards the far end: δ falls from 15 to about the opening
    assert states[-1].delta_mm == pytest.approx(11.5, abs=0.2)


def test_tuck_sliding_with_a_fixed_grasp_keeps_finger1_and_opens() -> None:
    g = prim.PartGeometry(48.0, 3.0, 15.0)
    start = prim.place(prim.state(g, R(20), R(38)), g.thickness_mm)
    states = prim.tuck_sliding(g, start, R(1), theta_end=R(1), fixed_grasp=True)
    _tuck_checks(g, states)
    assert all(s.delta_mm == pytest.approx(15.0, abs=1e-6) for s in states)
    openings = [s.opening_mm for s in states]
    assert all(b >= a - 1e-9 for a, b in itertools.pairwise(openings))
    assert openings[-1] == pytest.approx(np.hypot(15.0, 1.5), abs=1e-6)  # δ0 and t/2
