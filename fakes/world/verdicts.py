"""What became of the part: the world's verdicts for the snapshot (grasped, slipped, inserted,
dropped) and the geometry they rest on (the part's box against the pocket and the holder).

:class:`PartVerdicts` judges one part pose (pure geometry on the scene); :class:`GraspTracker`
follows the grasp step by step and tells a slip from a release or a placing.
"""

from __future__ import annotations

import numpy as np

from sdi_hw.fakes.world.base import Array
from sdi_hw.fakes.world.scene import Scene
from sdi_hw.geometry import invert

#: A part is "inserted" when its box lies inside the pocket within this tolerance (m) ...
INSERTED_TOL_M = 0.001
#: ... and its length is within this angle of the floor (rad).
INSERTED_TILT_RAD = np.radians(5.0)
#: The part still "stands in its holder" within these of its home pose (m, rad).
HOME_TOL_M = 0.005
HOME_TILT_RAD = np.radians(10.0)
#: A grasp counts as lost after this long without both pads on the part (s): contacts flicker
#: for a step or two while a pad slides, which is not a drop.
GRASP_LOST_S = 0.05
#: Losing the grasp with the part already in the pocket within this tilt of the floor is the
#: end of the tuck (contact B slides off finger #2's tip), not a slip (rad).
PLACED_TILT_RAD = np.radians(10.0)
#: Opening the hand more than this beyond its last grasping opening is a release, not a slip (m).
RELEASE_MARGIN_M = 0.003
#: Both pads on the part grasp it only with the fingers at least this fraction of its thickness
#: apart: closed fingers pressed on its top edge (the grasp's edge search) touch it with both
#: pads too, and ``part_grasped`` fired there, seconds before the grasp (a fault scheduled "12 s
#: after the grasp" came ~4 s early, in another state).
GRASP_MIN_OPENING_FRACTION = 0.5


class PartVerdicts:
    """Judgements of a part pose (the part frame, lower tip centre, in base) in one scene."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene

    def outcome(self, t_base_part: Array, grasped: bool, slipped: bool) -> tuple[bool, bool]:
        """(inserted, dropped): in the pocket, let go, not slipped; or neither held, inserted
        nor standing in its holder (a slip counts as dropped wherever the part came to lie)."""
        in_pocket = not grasped and self.in_pocket(t_base_part)
        inserted = in_pocket and not slipped
        dropped = not grasped and not inserted and (slipped or not self.at_home(t_base_part))
        return inserted, dropped

    def placed(self, t_base_part: Array) -> bool:
        """Within ``PLACED_TILT_RAD`` of the floor with its lower end in the pocket and its
        whole box over the pocket (between the walls, on or above the floor): a part that
        leaves the hand there falls the rest of the way flat into it. Its raised end may stand
        above the rim while it is tilted: the 385 mm container lid let go at θ = 0.5° (finger #2
        off its tip before the release opened the hand; on a busy machine, 3 of 4 trials
        through ``sdi run``) has its far end 3.2 mm up, its top 15.2 mm above the floor of a
        10 mm pocket, and then lay in the pocket -- it was judged a slip (dropped) because the
        whole-box test ``in_pocket`` was applied to the tilted part."""
        if not self.lies_within(t_base_part, PLACED_TILT_RAD):
            return False
        corners = self.corners_in_hole(t_base_part)
        if not self.inside(corners[[0, 2, 4, 6]]):  # z = 0 on the part: its lower end
            return False
        floor, width, _ = self.scene.hole_dims_m
        c, tol = corners, INSERTED_TOL_M
        return bool(
            (c[:, 0] >= -tol).all()
            and (c[:, 0] <= floor + tol).all()
            and (np.abs(c[:, 1]) <= width / 2 + tol).all()
            and (c[:, 2] >= -tol).all()
        )

    def tucking(self, t_base_part: Array) -> bool:
        """In the tuck (θ below the plan's ε2) with the part's lower end already in the pocket:
        a part that leaves the hand there drops the rest of the way into the pocket, which is
        where the tuck takes it. Measured: the dry cell, its spring pushed, clears the far
        wall and falls off finger #1 at θ ≈ 19° (< ε2 = 30°) whenever mu_b is 0.85x nominal
        (2 of 4 trials), and lies in its receptacle. A part lost in the regrasp (at θ0 > ε2)
        is still a slip."""
        eps2 = np.radians(self.scene.scenario.plan.eps2_deg)
        if eps2 <= PLACED_TILT_RAD:
            return False
        lower_end = self.corners_in_hole(t_base_part)[[0, 2, 4, 6]]  # z = 0 on the part
        return self.inside(lower_end) and self.lies_within(t_base_part, eps2)

    def corners_in_hole(self, t_base_part: Array) -> Array:
        """The part box's eight corners in the hole frame (even rows: its lower end)."""
        t, w, length = self.scene.part_dims_m
        xs = np.array(
            [[sx * t / 2, sy * w / 2, z] for sx in (-1, 1) for sy in (-1, 1) for z in (0, length)]
        )
        local = invert(self.scene.t_base_hole) @ t_base_part
        return xs @ local[:3, :3].T + local[:3, 3]

    def inside(self, corners_in_hole: Array) -> bool:
        """Every corner between the pocket's walls, on or above its floor, below its rim."""
        floor, width, depth = self.scene.hole_dims_m
        # A part thicker than the hole is deep (the 14 mm dry cell in its 10 mm receptacle)
        # lies in it when it lies on the floor between the walls; it stands proud of the rim.
        top = max(depth, self.scene.part_dims_m[0])
        c, tol = corners_in_hole, INSERTED_TOL_M
        return bool(
            (c[:, 0] >= -tol).all()
            and (c[:, 0] <= floor + tol).all()
            and (np.abs(c[:, 1]) <= width / 2 + tol).all()
            and (c[:, 2] >= -tol).all()
            and (c[:, 2] <= top + tol).all()
        )

    def lies_within(self, t_base_part: Array, tilt: float) -> bool:
        """The part's long axis within ``tilt`` of the pocket's floor."""
        axis_out = float(self.scene.t_base_hole[:3, 2] @ t_base_part[:3, 2])
        return bool(abs(axis_out) < np.sin(tilt))

    def in_pocket(self, t_base_part: Array, tilt: float = INSERTED_TILT_RAD) -> bool:
        """The whole box inside the pocket, lying within ``tilt`` of its floor."""
        corners = self.corners_in_hole(t_base_part)
        return self.inside(corners) and self.lies_within(t_base_part, tilt)

    def at_home(self, t_base_part: Array) -> bool:
        """Still standing in its holder."""
        home = self.scene.t_base_part_home
        near = np.linalg.norm(t_base_part[:3, 3] - home[:3, 3]) < HOME_TOL_M
        upright = float(t_base_part[:3, 2] @ home[:3, 2]) > np.cos(HOME_TILT_RAD)
        return bool(near and upright)


class GraspTracker:
    """Grasped / slipped, updated after every step (stepping thread only): a grasp begins with
    both pads on the part and the fingers apart across it (``GRASP_MIN_OPENING_FRACTION``), and
    lasts while both pads touch it, or one pad presses it against the hole (``hole_geoms``).

    The second is the regrasp's hold: the fingers open a little at a time and the part turns
    about G after them, so between steps finger #1's pad leaves it while finger #2 pins it to
    the hole. Counting only two-pad contact read that as a slip, dozens of times in every dry
    cell run, and a slip latched by the last of them (no two-pad contact after it) failed a
    part lying in its pocket.

    A grasp lost while the hand was not opened past its holding opening, before the part lay
    in the pocket, is a slip -- latched until the next grasp, so a part that slipped out and
    happened to fall into the hole still counts as dropped, not inserted."""

    def __init__(
        self,
        verdicts: PartVerdicts,
        dt: float,
        g_part: int,
        g_pad1: int,
        g_pad2: int,
        hole_geoms: Array,
    ) -> None:
        self._verdicts = verdicts
        self._min_opening = GRASP_MIN_OPENING_FRACTION * verdicts.scene.part_dims_m[0]
        self._dt = dt
        self._g_part, self._g_pad1, self._g_pad2 = g_part, g_pad1, g_pad2
        self._is_hole = np.asarray(hole_geoms, dtype=bool)
        #: Both pads on the part (within ``GRASP_LOST_S``).
        self.grasped = False
        #: The last grasp ended in a slip.
        self.slipped = False
        self._ungrasped_steps = 0
        self._held_opening = 0.0

    def update(self, pairs: Array, opening: float, setpoint: float, t_base_part: Array) -> None:
        """After a step: the touching geom pairs, the fingers' opening and servo set-point, and
        the part's pose."""
        on_part = pairs[(pairs == self._g_part).any(axis=1)]
        other = on_part.sum(axis=1) - self._g_part  # the geom each contact pairs the part with
        pad1, pad2 = bool((other == self._g_pad1).any()), bool((other == self._g_pad2).any())
        pinned = self.grasped and (pad1 or pad2) and bool(self._is_hole[other].any())
        if (pad1 and pad2 and opening >= self._min_opening) or pinned:
            self.grasped, self.slipped = True, False
            self._ungrasped_steps = 0
            self._held_opening = opening
            return
        if not self.grasped:
            return
        self._ungrasped_steps += 1
        if self._ungrasped_steps * self._dt < GRASP_LOST_S:
            return
        self.grasped = False
        released = setpoint > self._held_opening + RELEASE_MARGIN_M
        v = self._verdicts
        placed = v.placed(t_base_part) or v.tucking(t_base_part)
        self.slipped = not (released or placed)
