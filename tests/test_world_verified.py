"""The world's side of the verified end and of a timed slip: ``knock_part_out`` takes an inserted
part out of its pocket (the executive's last look must then say so), and ``part_grasped`` means
a grasp, not closed fingertips pressed on the part's top edge (the grasp's edge search)."""

from __future__ import annotations

import numpy as np
import pytest

from sdi_hw.fakes.world import drive, verdicts
from sdi_hw.fakes.world.mujoco_world import MujocoWorld
from sdi_hw.geometry import invert
from sdi_hw.planner import plan


def press_closed_fingers_on_the_top_edge(world: MujocoWorld) -> None:
    """What the grasp's edge search does: closed fingertips down onto the part until 3 N."""
    home = world.scene.t_base_part_home
    length = world.scene.part_dims_m[2]
    drive.set_opening(world, 0.0)
    drive.move_tcp(world, drive.tool_down(home[0, 3], home[1, 3], home[2, 3] + length + 0.03))
    drive.guarded_move(world, (0, 0, -1), 3.0)
    world.step_for(0.2)


def test_closed_fingertips_on_the_top_edge_are_no_grasp() -> None:
    world = MujocoWorld("card")
    press_closed_fingers_on_the_top_edge(world)
    snap = world.snapshot()
    pads = {c for c in snap.contacts if "part" in c and "pad" in c}
    assert len(pads) == 2, snap.contacts  # both pads touch the part ...
    assert not snap.part_grasped  # ... but do not hold it


def test_without_the_opening_rule_the_top_edge_read_as_a_grasp(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The rule is what tells them apart (the event fired there before it)."""
    monkeypatch.setattr(verdicts, "GRASP_MIN_OPENING_FRACTION", 0.0)
    world = MujocoWorld("card")
    press_closed_fingers_on_the_top_edge(world)
    assert world.snapshot().part_grasped


def test_a_real_grasp_still_counts() -> None:
    world = MujocoWorld("card")
    drive.pick(world, 0.04)  # raises unless part_grasped
    assert world.snapshot().part_grasped


def test_knock_part_out_moves_the_part_over_the_wall_at_the_next_step() -> None:
    world = MujocoWorld("card")
    world.step_for(0.2)  # the part settles in its holder
    before = world.part_pose()
    world.knock_part_out()
    world.step_for(world.timestep_s)
    after = world.part_pose()
    hole = world.scene.t_base_hole
    _, w_h, depth = world.scene.hole_dims_m
    _, w_p, _ = world.scene.part_dims_m
    shift = invert(hole)[:3, :3] @ (after[:3, 3] - before[:3, 3])
    np.testing.assert_allclose(shift, [0.0, (w_h + w_p) / 2 + 0.005, depth + 0.001], atol=2e-4)
    np.testing.assert_allclose(after[:3, :3], before[:3, :3], atol=1e-3)


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_an_inserted_card_knocked_out_lies_on_the_rim_not_inserted() -> None:
    world = MujocoWorld("card")
    p = plan(world.scene.scenario)
    assert p.feasible, p.reason
    result = drive.run_insertion(world, drive.poses_from_plan(p))
    assert result.inserted and not result.dropped
    # The hand away first (the executive's retreat), then the knock.
    up = world.flange_pose() @ world.scene.t_flange_tcp
    up[2, 3] += 0.05
    drive.move_tcp(world, up)
    world.knock_part_out()
    world.step_for(0.5)
    snap = world.snapshot()
    assert not snap.part_inserted and not snap.part_grasped and snap.part_dropped
    local = invert(world.scene.t_base_hole) @ snap.t_base_part
    _, w_h, depth = world.scene.hole_dims_m
    t = world.scene.part_dims_m[0]
    assert local[1, 3] > w_h / 2  # beyond the +y wall
    assert depth - 0.001 < local[2, 3] < depth + t + 0.002  # lying on its top
