"""Why a part was not inserted: the physical cause, from the world's contact state over the run.

:class:`CauseTracker` follows the part from its first contact with the hole while held (contact
G) to the release (and past it for ``part left the plane``), one :class:`Sample` at a time
(the world feeds it every ``EVERY_STEPS`` steps, from MuJoCo's contacts and the part's pose),
and latches the first time of each event:

- ``slid at G``: the part's lower tip moved along the floor more than ``SLID_MM`` from where it
  first touched (the lego's push-slide is 2 mm, the dry cell's spring push 4 mm towards G,
  inside the wall: neither is a slide away from it);
- ``lost contact at G``: held, no contact with the hole for ``LOST_S``;
- ``part left the plane``: its lower tip's centre moved across the insertion plane (the hole
  frame's y, the paper's Fig. 2 z) more than ``PLANE_MM`` from where it first touched, or its
  width axis turned out of the hole's more than ``PLANE_DEG`` -- while held, or after a
  release that was not a slip, until the end; let go, its long axis turned about the hole's
  normal instead (a loose part may roll about its length and stay in the plane). Session 13:
  the lego without side walls failed 3 of 20 with its block 2.5-4.6 mm across the plane and
  no event while held; tracking ended at the release, so the world could only call it
  dropped;
- ``part dropped``: after contact G, the grasp ended in a slip (``verdicts.GraspTracker``; a
  slip before G that the fingers recover from is none; one they do not ends ``dropped``);
- ``jammed``: the hole pushed on the part with more than ``JAM_N`` for ``JAM_S``.

A failed run's cause is its earliest event (the ones after it follow from it); with none, a
part the world finds dropped was ``part dropped`` before G, and otherwise ``None`` (a fault
before contact G, say). The thresholds are this module's choices, fixed before any trial ran.
Checked on the card driven along its plan (direct drive,
``tests/test_world_insertion.py``): inserted at θ0 = 30° with no event but ``jammed`` (the
tuck, which direct drive pushes without the executive's 60 N limit, held > 50 N at 36.0 s);
at θ0 = 80° ``slid at G`` at 31.9 s, then ``jammed``. So ``jammed`` is not yet known to stay
clear of a successful run under the executive; it names a failure only when it came first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sdi_hw.fakes.world.base import Array

CAUSES = ("slid at G", "lost contact at G", "part left the plane", "part dropped", "jammed")
#: The world samples the contact state every this many steps (100 Hz at 2 ms).
EVERY_STEPS = 5
SLID_MM = 3.0
LOST_S = 0.1
PLANE_MM = 3.0
PLANE_DEG = 10.0
JAM_N = 50.0
JAM_S = 0.2


@dataclass(frozen=True)
class Sample:
    """The world's state at one time: the part frame in the hole frame (origin at G, x along
    the floor, y across the plane, z out of the hole), whether the part touches any of the
    hole's geoms and how hard (N), and the grasp (``GraspTracker``'s flags)."""

    t_s: float
    part_in_hole: Array
    touches_hole: bool
    hole_force_n: float
    grasped: bool
    slipped: bool


class CauseTracker:
    """The first time of each event of ``CAUSES`` (world thread, or a test's synthetic trace)."""

    def __init__(self) -> None:
        self.events: dict[str, float] = {}
        self._ref: tuple[float, float] | None = None  # tip x and centre y at first contact (m)
        self._last_touch = 0.0
        self._jam_since: float | None = None
        self._released = False
        self._done = False

    def update(self, s: Sample) -> None:
        if self._done:
            return
        if self._released or (not s.grasped and self._ref is not None):
            if s.slipped and not self._released:
                self._latch("part dropped", s.t_s)
                self._done = True  # what follows a slip follows from it
                return
            self._released = True  # let go: only leaving the plane counts from here
            self._left_plane(s, let_go=True)
            return
        if not s.grasped:
            return
        tip_x = float(s.part_in_hole[0, 3])
        if self._ref is None:
            if s.touches_hole:
                self._ref = (tip_x, float(s.part_in_hole[1, 3]))
                self._last_touch = s.t_s
            return
        if s.touches_hole:
            self._last_touch = s.t_s
        elif s.t_s - self._last_touch >= LOST_S:
            self._latch("lost contact at G", self._last_touch)
        if tip_x - self._ref[0] > SLID_MM / 1e3:
            self._latch("slid at G", s.t_s)
        self._left_plane(s)
        if s.hole_force_n > JAM_N:
            self._jam_since = s.t_s if self._jam_since is None else self._jam_since
            if s.t_s - self._jam_since >= JAM_S:
                self._latch("jammed", self._jam_since)
        else:
            self._jam_since = None

    def _left_plane(self, s: Sample, let_go: bool = False) -> None:
        """Across the plane by more than ``PLANE_MM``, or turned out of it by more than
        ``PLANE_DEG``: held, its width axis out of the hole's; let go, its long axis turned
        about the hole's normal (a part lying loose may roll about its own length -- the
        dry cell in its receptacle, 2 mm wider than it, did in 3 of 20 inserted trials --
        which leaves it in the plane)."""
        assert self._ref is not None
        r = s.part_in_hole
        across = abs(float(r[1, 3]) - self._ref[1]) > PLANE_MM / 1e3  # the lower tip's centre
        if let_go:
            turned = abs(float(r[1, 2])) > np.sin(np.radians(PLANE_DEG))  # long axis along y
        else:
            turned = abs(float(r[1, 1])) < np.cos(np.radians(PLANE_DEG))  # width axis off y
        if across or turned:
            self._latch("part left the plane", s.t_s)

    def _latch(self, cause: str, t_s: float) -> None:
        self.events.setdefault(cause, t_s)

    def cause(self, inserted: bool, dropped: bool = False) -> str | None:
        """The failure's cause: the earliest event; a part that never reached G and lies
        dropped: ``part dropped``; None for an inserted part or no event."""
        if inserted:
            return None
        if not self.events:
            return "part dropped" if dropped else None
        return min(self.events, key=lambda k: self.events[k])

    def report(self, inserted: bool, dropped: bool = False) -> dict[str, object]:
        """The cause, the events, and where the part first touched the hole while held: its
        lower tip's x along the floor from G and its centre's y across the plane (mm; None
        when it never did), contact G's position error."""
        touch = None if self._ref is None else [round(1e3 * v, 3) for v in self._ref]
        return {
            "cause": self.cause(inserted, dropped),
            "events": {k: round(v, 3) for k, v in sorted(self.events.items(), key=lambda x: x[1])},
            "first_touch_mm": touch,
        }
