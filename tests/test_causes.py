"""The world's physical cause of a failure (fakes/world/causes.py), on synthetic contact traces."""

from __future__ import annotations

import numpy as np
import pytest

from sdi_hw.fakes.world.causes import (
    JAM_N,
    JAM_S,
    LOST_S,
    PLANE_DEG,
    PLANE_MM,
    SLID_MM,
    CauseTracker,
    Sample,
)
from sdi_hw.geometry import rotation_about_axis, se3

DT = 0.01


def pose(x_mm: float = 0.0, y_mm: float = 0.0, yaw_deg: float = 0.0) -> np.ndarray:
    """The part frame in the hole frame: its lower tip at (x, y) on the floor, yawed about the
    hole's z."""
    return se3(rotation_about_axis((0, 0, 1.0), np.radians(yaw_deg)), (x_mm / 1e3, y_mm / 1e3, 0))


def trace(steps: list[dict], t0: float = 0.0) -> CauseTracker:
    """Feed a tracker: before these, 0.5 s in the air held, then 0.5 s at G."""
    tr = CauseTracker()
    t = t0
    base = {"part_in_hole": pose(), "hole_force_n": 5.0, "grasped": True, "slipped": False}
    for touches in [False] * 50 + [True] * 50:
        tr.update(Sample(t, **{**base, "touches_hole": touches}))
        t += DT
    for s in steps:
        tr.update(Sample(t, **{**base, "touches_hole": True, **s}))
        t += DT
    return tr


def test_a_clean_insertion_has_no_cause_and_no_event() -> None:
    tr = trace([{"part_in_hole": pose(x_mm=0.5)}] * 100 + [{"grasped": False}] * 10)
    assert tr.events == {} and tr.cause(inserted=True) is None and tr.cause(inserted=False) is None


def test_a_slide_along_the_floor_past_the_bound_is_slid_at_g() -> None:
    steps = [{"part_in_hole": pose(x_mm=SLID_MM * k / 50)} for k in range(80)]
    tr = trace([*steps, {"grasped": False, "slipped": True}])
    assert tr.cause(inserted=False) == "slid at G"
    assert tr.events["slid at G"] < tr.events["part dropped"]
    assert tr.cause(inserted=True) is None


def test_held_in_the_air_after_contact_is_lost_contact_at_g() -> None:
    steps = [{"touches_hole": False}] * round(2 * LOST_S / DT)
    tr = trace(steps)
    assert tr.cause(inserted=False) == "lost contact at G"
    short = trace([{"touches_hole": False}] * round(0.5 * LOST_S / DT))
    assert short.events == {}  # a flicker is no loss


@pytest.mark.parametrize(
    "moved", [pose(y_mm=PLANE_MM + 0.5), pose(yaw_deg=PLANE_DEG + 2), pose(y_mm=-(PLANE_MM + 1))]
)
def test_moving_across_the_plane_or_turning_out_of_it_is_left_the_plane(moved: np.ndarray) -> None:
    tr = trace([{"part_in_hole": moved}] * 5)
    assert tr.cause(inserted=False) == "part left the plane"


def test_within_the_plane_bounds_nothing_is_named() -> None:
    tr = trace([{"part_in_hole": pose(y_mm=PLANE_MM - 0.5, yaw_deg=PLANE_DEG - 2)}] * 20)
    assert tr.events == {}


def test_a_slip_is_part_dropped_and_nothing_after_the_release_counts() -> None:
    tr = trace([{"grasped": False, "slipped": True}, {"part_in_hole": pose(y_mm=20)}])
    assert tr.cause(inserted=False) == "part dropped"
    assert set(tr.events) == {"part dropped"}


def test_a_part_let_go_that_then_leaves_the_plane_left_the_plane() -> None:
    """The lego without side walls: no event while held; let go, the block drifts across."""
    released = {"grasped": False, "slipped": False}
    tr = trace([released, {**released, "part_in_hole": pose(x_mm=20, y_mm=1)}])
    assert tr.events == {}  # along the floor after the release: nothing (the tuck's fall)
    tr.update(Sample(9.0, pose(y_mm=PLANE_MM + 1), True, 0.0, False, False))
    assert tr.cause(inserted=False, dropped=True) == "part left the plane"
    assert tr.events == {"part left the plane": 9.0}


def test_a_part_let_go_that_rolls_about_its_length_stays_in_the_plane() -> None:
    """Lying loose in a pocket wider than it, a part may roll about its own long axis (its
    width axis then leaves the hole's y): no event; turned about the hole's normal, it is."""
    released = {"grasped": False, "slipped": False}
    roll = se3(rotation_about_axis((0, 0, 1.0), np.radians(40)), (0.0, 0.0, 0.0))
    flat = se3(rotation_about_axis((0, 1.0, 0), np.radians(90)), (0.0, 0.0, 0.0))  # z along x
    tr = trace([released, {**released, "part_in_hole": flat @ roll}])
    assert tr.events == {}
    yawed = rotation_about_axis((0, 0, 1.0), np.radians(PLANE_DEG + 5)) @ flat[:3, :3]
    tr.update(Sample(9.0, se3(yawed, (0.0, 0.0, 0.0)), True, 0.0, False, False))
    assert tr.events == {"part left the plane": 9.0}


def test_a_slip_before_g_is_no_event_but_a_part_left_dropped_is_dropped() -> None:
    tr = CauseTracker()
    held = {"part_in_hole": pose(y_mm=90), "touches_hole": False, "hole_force_n": 0.0}
    tr.update(Sample(0.0, **held, grasped=False, slipped=True))
    tr.update(Sample(0.1, **held, grasped=True, slipped=False))  # the fingers have it again
    assert tr.events == {} and tr.cause(False) is None
    assert tr.cause(inserted=False, dropped=True) == "part dropped"


def test_a_sustained_push_is_jammed_and_a_spike_is_not() -> None:
    spike = trace([{"hole_force_n": JAM_N + 20}] * round(0.5 * JAM_S / DT))
    assert spike.events == {}
    tr = trace([{"hole_force_n": JAM_N + 5}] * round(2 * JAM_S / DT))
    assert tr.cause(inserted=False) == "jammed"
    assert tr.report(False)["cause"] == "jammed"


def test_the_earliest_event_is_the_cause() -> None:
    steps = [{"hole_force_n": JAM_N + 5}] * round(2 * JAM_S / DT)
    steps += [{"part_in_hole": pose(y_mm=10)}]
    tr = trace(steps)
    assert tr.cause(inserted=False) == "jammed"
    assert list(tr.report(False)["events"]) == ["jammed", "part left the plane"]  # type: ignore[arg-type]


def test_the_report_gives_where_the_part_first_touched_the_hole() -> None:
    tr = CauseTracker()
    tr.update(Sample(0.0, pose(), False, 0.0, True, False))  # held, in the air
    assert tr.report(False)["first_touch_mm"] is None
    tr.update(Sample(0.01, pose(x_mm=1.25, y_mm=-0.5), True, 3.0, True, False))
    tr.update(Sample(0.02, pose(x_mm=2.0, y_mm=0.5), True, 3.0, True, False))  # later: not it
    assert tr.report(True)["first_touch_mm"] == [1.25, -0.5]
