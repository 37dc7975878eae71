"""The world's judge when the hand lets go of a part (``sdi_hw.fakes.world.verdicts``): a part
let go nearly flat with its lower end in the pocket and its box over the pocket is placed (it
falls the rest of the way in), even while its raised end stands above the rim; a part let go
on the lip, over a side wall or steeply tilted is not."""

from __future__ import annotations

import numpy as np
import pytest

from sdi_hw.fakes.world.mujoco_world import MujocoWorld
from sdi_hw.geometry import se3


@pytest.fixture(scope="module")
def lid() -> MujocoWorld:
    return MujocoWorld("lid")


def _part(world: MujocoWorld, x_mm: float, y_mm: float, theta_deg: float) -> np.ndarray:
    """The part lying along the floor (its upper face up), its lower end's bottom edge at
    ``x_mm`` from G and on the floor, ``y_mm`` off the hole's middle, its far end raised by
    ``theta_deg``."""
    t, _, _ = world.scene.part_dims_m
    a = np.radians(theta_deg)
    # Part axes in the hole frame: z (length) along the floor, raised by a; x (the upper
    # face's normal) out of the hole; y to make it right-handed.
    z = np.array([np.cos(a), 0.0, np.sin(a)])
    x = np.array([-np.sin(a), 0.0, np.cos(a)])
    r = np.column_stack([x, np.cross(z, x), z])
    origin = np.array([x_mm / 1000, y_mm / 1000, 0.0]) + r @ np.array([t / 2, 0.0, 0.0])
    return world.scene.t_base_hole @ se3(r, origin)


def test_nearly_flat_in_the_pocket_is_placed_though_its_far_end_is_above_the_rim(lid) -> None:
    part = _part(lid, 0.5, 0.0, 0.5)
    corners = lid.verdicts.corners_in_hole(part)
    assert corners[:, 2].max() > lid.scene.hole_dims_m[2] + 0.004  # 385 mm at 0.5 deg
    assert not lid.verdicts.in_pocket(part)  # the whole-box test of the final judge: not yet in
    assert lid.verdicts.placed(part)
    assert lid.verdicts.in_pocket(_part(lid, 0.5, 0.0, 0.0))  # and flat it is inserted


@pytest.mark.parametrize(
    ("x_mm", "y_mm", "theta_deg", "why"),
    [
        (-2.5, 0.0, 0.5, "lower end on the lip"),
        (0.5, 4.0, 0.5, "over a side wall"),
        (0.5, 0.0, 12.0, "tilted past 10 deg"),
        (20.0, 0.0, 0.5, "far end past the far wall"),
    ],
)
def test_let_go_outside_the_pocket_is_not_placed(lid, x_mm, y_mm, theta_deg, why) -> None:
    assert not lid.verdicts.placed(_part(lid, x_mm, y_mm, theta_deg)), why
