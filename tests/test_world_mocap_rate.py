"""The world's mocap set-point follows the commanded flange no faster than the arm can move
(``MOCAP_MAX_SPEED_M_S`` / ``MOCAP_MAX_RATE_RAD_S``): a host stall must not become a jump."""

from __future__ import annotations

import numpy as np
import pytest

from sdi_hw.fakes.world import mocap as mw
from sdi_hw.fakes.world.mocap import toward
from sdi_hw.fakes.world.mujoco_world import MujocoWorld
from sdi_hw.geometry import se3


def _rot_z(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])


def _mocap(world: MujocoWorld) -> tuple[np.ndarray, np.ndarray]:
    i = world._mocap
    return world.data.mocap_pos[i].copy(), world.data.mocap_quat[i].copy()


def _angle(q1: np.ndarray, q2: np.ndarray) -> float:
    return float(2 * np.arccos(min(1.0, abs(float(q1 @ q2)))))


@pytest.fixture(scope="module")
def world() -> MujocoWorld:
    return MujocoWorld("card")


def test_a_jump_in_the_command_is_caught_up_at_the_arms_top_speed(world: MujocoWorld) -> None:
    dt = world.timestep_s
    start = world.flange_pose()
    p0, _ = _mocap(world)
    goal = start.copy()
    goal[:3, 3] += (0.05, 0.0, 0.0)  # 50 mm at once: what a 0.2 s stall at 0.25 m/s leaves
    world.set_flange_pose(goal)
    world.step_for(dt)
    p1, _ = _mocap(world)
    assert np.linalg.norm(p1 - p0) <= mw.MOCAP_MAX_SPEED_M_S * dt * (1 + 1e-9)
    assert np.linalg.norm(p1 - p0) > 0.5 * mw.MOCAP_MAX_SPEED_M_S * dt  # it does move
    n = int(np.ceil(0.05 / (mw.MOCAP_MAX_SPEED_M_S * dt)))
    world.step_for(n * dt)
    p2, _ = _mocap(world)
    np.testing.assert_allclose(p2, goal[:3, 3], atol=1e-9)  # and then arrives exactly


def test_a_turn_is_caught_up_at_the_top_rate_with_the_tcp_in_step(world: MujocoWorld) -> None:
    dt = world.timestep_s
    start = world.flange_pose()
    _, q0 = _mocap(world)
    goal = start.copy()
    goal[:3, :3] = _rot_z(20.0) @ start[:3, :3]
    world.set_flange_pose(goal)
    world.step_for(dt)
    _, q1 = _mocap(world)
    assert _angle(q0, q1) == pytest.approx(mw.MOCAP_MAX_RATE_RAD_S * dt, rel=1e-6)
    world.step_for(0.2)  # 20 deg at 180 deg/s: 0.11 s
    _, q2 = _mocap(world)
    assert _angle(q2, mw.mat_quat(goal[:3, :3])) < 1e-6  # arccos near 1: ~3e-8 of rounding


def test_moves_within_the_limits_are_applied_unchanged(world: MujocoWorld) -> None:
    dt = world.timestep_s
    goal = world.flange_pose()
    goal[:3, 3] += (0.0, 0.5 * mw.MOCAP_MAX_SPEED_M_S * dt, 0.0)
    goal[:3, :3] = _rot_z(np.degrees(0.5 * mw.MOCAP_MAX_RATE_RAD_S * dt)) @ goal[:3, :3]
    world.set_flange_pose(goal)
    world.step_for(dt)
    p, q = _mocap(world)
    np.testing.assert_allclose(p, goal[:3, 3], atol=1e-12)
    assert _angle(q, mw.mat_quat(goal[:3, :3])) < 1e-6  # arccos near 1: ~3e-8 of rounding


def test_toward_moves_the_tcp_and_the_rotation_by_the_same_fraction() -> None:
    t_tcp = se3(np.eye(3), (0.0, 0.0, 0.2))
    cur = np.eye(4)
    goal = se3(_rot_z(30.0), (0.01, 0.0, 0.0))
    out = toward(cur, goal, 1.0, np.radians(3.0), t_tcp)  # the rotation limits: 1/10
    a, b, o = cur @ t_tcp, goal @ t_tcp, out @ t_tcp
    np.testing.assert_allclose(o[:3, 3], a[:3, 3] + 0.1 * (b[:3, 3] - a[:3, 3]), atol=1e-12)
    np.testing.assert_allclose(o[:3, :3], _rot_z(3.0), atol=1e-12)
