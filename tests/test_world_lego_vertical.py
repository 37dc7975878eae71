"""The lego block and the vertical hole along the planner's path on the MuJoCo world.

Driven directly (``sdi_hw.fakes.world.drive``, no wire): pick at δ0, contact G by force, the planned
tilt, regrasp, tilt and tuck, open and back out. Only the outcome is read from ground truth.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sdi_hw.config import load_scenario
from sdi_hw.fakes.world import drive
from sdi_hw.fakes.world.mujoco_world import MujocoWorld
from sdi_hw.geometry import invert, se3
from sdi_hw.planner import plan

#: The paper's abort threshold (Thresholds.max_force_n).
MAX_FORCE_N = 60.0


def _drive(name: str) -> tuple[MujocoWorld, dict[str, float]]:
    p = plan(load_scenario(name))
    assert p.feasible, p.reason
    world = MujocoWorld(name)
    delta0 = p.delta0_mm / 1000
    drive.pick(world, delta0)
    frame = drive.contact_corner(world, delta0)
    peaks = {}
    for primitive in ("tilt", "regrasp", "tilt2", "tuck"):
        seg = [w for w in p.path if w.primitive == primitive]
        peaks[primitive] = drive.drive_waypoints(world, frame, seg)
        assert world.snapshot().part_grasped, primitive
    drive.release(world, p.path[-1].opening_mm / 1000)
    return world, peaks


@pytest.mark.slow
def test_lego_block_ends_inserted_and_its_tuck_stays_far_under_the_limit() -> None:
    world, peaks = _drive("lego")
    # The tuck rigidly about finger #2's tip reached 142 N (B past the tip) and, at a fixed
    # opening, 67 N (finger #1 dragging the block off the corner wall): 21 N now.
    assert peaks["tuck"] < MAX_FORCE_N / 2, peaks
    assert max(peaks.values()) < MAX_FORCE_N, peaks
    snap = world.snapshot()
    assert snap.part_inserted and not snap.part_dropped and not snap.part_grasped
    assert snap.contacts == ["hole_floor-part"]


@pytest.mark.slow
def test_card_released_in_the_vertical_hole_rests_on_its_ledge_in_the_pocket() -> None:
    world, peaks = _drive("vertical")
    assert max(peaks.values()) < MAX_FORCE_N, peaks
    world.step_for(1.0)  # it stays there
    snap = world.snapshot()
    assert snap.part_inserted and not snap.part_dropped and not snap.part_grasped
    # Flat against the pocket's back, standing on the ledge (gravity along the hole's floor).
    assert snap.contacts == ["hole_floor-part", "hole_wall_corner-part"]
    local = np.linalg.inv(world.hole_pose()) @ world.part_pose()
    t = world.scene.part_dims_m[0]
    assert local[2, 3] == pytest.approx(t / 2, abs=0.5e-3)  # its mid-thickness, in the pocket
    assert abs(local[2, 2]) < np.sin(np.radians(2.0))  # lying along the floor


@pytest.mark.parametrize("axis", [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0)])
def test_held_card_stays_put_in_the_grasp_through_a_fast_turn_of_the_hand(
    axis: tuple[float, float, float],
) -> None:
    """The view move of ``sdi run`` turns the hand 140 deg at up to 5.5 rad/s. A ~40 N grasp
    holds a 20 g card against that with ~0.02 N of friction, so it must not move in the pads.
    With the free bodies' origins at the flange and the part's tip (0.29 m apart) MuJoCo's
    linear position update pushed it 3.0 mm out towards the fingertips; 0.34 mm now."""
    world = MujocoWorld("vertical")
    world.set_finger_force(40.0)
    drive.pick(world, plan(load_scenario("vertical")).delta0_mm / 1000)
    tcp_in_flange = world.scene.t_flange_tcp
    lifted = world.flange_pose() @ tcp_in_flange
    lifted[2, 3] += 0.05
    drive.move_tcp(world, lifted, speed_m_s=0.05)
    world.step_for(0.3)

    def in_hand() -> np.ndarray:
        return np.linalg.inv(world.tool_pose() @ tcp_in_flange) @ world.part_pose()

    before = in_hand()
    turn = lifted[:3, :3] @ np.asarray(axis)
    n = int(0.7 / world.timestep_s)
    for i in range(1, n + 1):
        s = 0.5 - 0.5 * np.cos(np.pi * i / n)
        rot = Rotation.from_rotvec(turn * s * np.radians(140.0)).as_matrix()
        world.set_flange_pose(se3(rot @ lifted[:3, :3], lifted[:3, 3]) @ invert(tcp_in_flange))
        world.step_for(world.timestep_s)
    world.step_for(0.3)
    after = in_hand()
    assert world.snapshot().part_grasped
    assert np.linalg.norm(after[:3, 3] - before[:3, 3]) < 0.5e-3
    assert np.allclose(after[:3, :3], before[:3, :3], atol=np.sin(np.radians(0.5)))
