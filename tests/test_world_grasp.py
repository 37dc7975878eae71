"""The world's grasp tracker (``sdi_hw.fakes.world.verdicts.GraspTracker``) on contact traces: a
regrasp that lets finger #1's pad leave the part while finger #2 pins it to the hole keeps the
grasp (it read as a slip in every dry cell trial of session 12, and one trial's part, lying in
its receptacle, was judged dropped); a part on one pad in the air, or on none, is a slip."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sdi_hw.fakes.world.mujoco_world import MujocoWorld
from sdi_hw.fakes.world.verdicts import GRASP_LOST_S, GraspTracker

DT = 0.002


@pytest.fixture(scope="module")
def world() -> MujocoWorld:
    return MujocoWorld("drycell")


def geom(world: MujocoWorld, name: str) -> int:
    return int(mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_GEOM, name))


def tracker(world: MujocoWorld) -> tuple[GraspTracker, dict[str, int]]:
    g = {n: geom(world, n) for n in ("part", "pad1", "pad2", "hole_floor")}
    is_hole = np.zeros(world.model.ngeom, dtype=bool)
    is_hole[g["hole_floor"]] = True
    return GraspTracker(world.verdicts, DT, g["part"], g["pad1"], g["pad2"], is_hole), g


def pairs(g: dict[str, int], *others: str) -> np.ndarray:
    return np.array([[g[o], g["part"]] for o in others], dtype=int).reshape(-1, 2)


def feed(t: GraspTracker, contacts: np.ndarray, world: MujocoWorld, opening: float) -> None:
    """The same contacts for twice the time a grasp may flicker, the part in its holder
    (not placed), the servo at the opening (no release)."""
    home = world.scene.t_base_part_home
    for _ in range(int(2 * GRASP_LOST_S / DT)):
        t.update(contacts, opening, opening, home)


def test_one_pad_pinning_the_part_to_the_hole_keeps_the_grasp(world) -> None:
    t, g = tracker(world)
    opening = world.scene.part_dims_m[0]
    feed(t, pairs(g, "pad1", "pad2"), world, opening)
    assert t.grasped
    feed(t, pairs(g, "pad2", "hole_floor"), world, opening + 0.0004)  # the regrasp's step
    assert t.grasped and not t.slipped


@pytest.mark.parametrize(
    ("left", "why"), [(("pad2",), "one pad, in the air"), (("hole_floor",), "no pad")]
)
def test_a_part_left_on_one_pad_in_the_air_or_on_no_pad_slipped(world, left, why) -> None:
    t, g = tracker(world)
    opening = world.scene.part_dims_m[0]
    feed(t, pairs(g, "pad1", "pad2"), world, opening)
    feed(t, pairs(g, *left), world, opening)
    assert not t.grasped and t.slipped, why


def test_one_pad_on_the_hole_begins_no_grasp(world) -> None:
    """Pinning keeps a grasp, never starts one: a loose pad brushing a part on the floor."""
    t, g = tracker(world)
    feed(t, pairs(g, "pad2", "hole_floor"), world, world.scene.part_dims_m[0])
    assert not t.grasped and not t.slipped
