"""The pure guards: force threshold with direction, consecutive samples and hysteresis; the
gripper's object status; vision results. Plus the guarded move against the doubles."""

from __future__ import annotations

import time

import numpy as np
import pytest
from doubles import ArmDouble, DoubleCell, FTDouble
from hypothesis import given, settings
from hypothesis import strategies as st

from sdi_hw.config.task import Guard
from sdi_hw.drivers.robotiq.errors import FTStaleData
from sdi_hw.errors import GuardNotTripped
from sdi_hw.executive.errors import NoObjectInGripper, NotSeen, PartLost
from sdi_hw.executive.guarded import guarded_move, sensor_direction
from sdi_hw.executive.guards import ForceGuard, require_object, require_sighting
from sdi_hw.executive.ports import GripOutcome, Sighting, WrenchSample
from sdi_hw.executive.trajectory import to_ur
from sdi_hw.executive.weight import WINDOW, WeightWatch
from sdi_hw.geometry import se3


def ws(fz: float, fx: float = 0.0, t: float = 0.0) -> WrenchSample:
    return WrenchSample(t, (fx, 0.0, fz))


def feed(g: ForceGuard, values: list[float]) -> int | None:
    """Index of the sample at which the guard trips, or None."""
    for i, v in enumerate(values):
        if g.update(ws(v)):
            return i
    return None


def guard(**kw) -> ForceGuard:
    base = dict(name="g", threshold_n=4.0, direction=(0, 0, 1), samples=3, hysteresis_n=1.0)
    return ForceGuard(**{**base, **kw})


def test_trips_after_n_consecutive_samples():
    assert feed(guard(), [0, 5, 5, 5, 5]) == 3
    assert feed(guard(samples=1), [0, 5]) == 1


def test_a_dip_below_the_hysteresis_band_resets_the_count():
    assert feed(guard(), [5, 5, 2.9, 5, 5, 0]) is None
    assert feed(guard(), [5, 5, 2.9, 5, 5, 5]) == 5


def test_readings_inside_the_band_hold_the_count():
    # 3.5 is below the threshold but above threshold - hysteresis: neither counts nor resets.
    assert feed(guard(), [5, 3.5, 5, 3.5, 5]) == 4


def test_direction_is_projected_and_opposite_force_never_trips():
    assert feed(guard(), [-10] * 10) is None
    g = guard(direction=(1, 0, 1))  # normalised: 45° between x and z
    assert g.update(ws(0.0, fx=10.0)) is False and g.value(ws(0.0, fx=10.0)) == pytest.approx(
        10 / np.sqrt(2)
    )


def test_norm_guard_without_direction():
    g = guard(direction=None, samples=1)
    assert g.value(WrenchSample(0, (3.0, 4.0, 0.0))) == pytest.approx(5.0)
    assert g.update(WrenchSample(0, (3.0, 4.0, 0.0)))


def test_max_seen_and_tripped_sample_are_kept():
    g = guard()
    feed(g, [1, 2, 6, 7, 8])
    assert g.max_seen_n == 8 and g.tripped_at is not None and g.tripped_at.force[2] == 8


def test_bad_guards_are_refused():
    with pytest.raises(ValueError):
        guard(hysteresis_n=5.0)
    with pytest.raises(ValueError):
        guard(direction=(0, 0, 0))
    with pytest.raises(ValueError):
        guard(samples=0)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-20, 20, allow_nan=False), max_size=60), st.integers(1, 5))
def test_never_trips_without_n_samples_at_or_above_threshold(values, n):
    g = guard(samples=n)
    i = feed(g, values)
    if i is None:
        return
    # The guard tripped at i: the n readings at or above the threshold since the last reset
    # are all there, and the sample that tripped it is one of them.
    assert values[i] >= 4.0
    assert sum(v >= 4.0 for v in values[: i + 1]) >= n


def test_object_status_guard():
    assert require_object(GripOutcome("object_closing", 5.0), "grasp").width_mm == 5.0
    with pytest.raises(NoObjectInGripper, match=r"ended 'reached' at 0\.0 mm"):
        require_object(GripOutcome("reached", 0.0), "grasp")
    with pytest.raises(NoObjectInGripper):
        require_object(GripOutcome("stopped", 20.0), "grasp")


def test_vision_guard():
    now = time.monotonic()
    ok = Sighting(True, np.eye(4), now)
    assert np.array_equal(require_sighting(ok, "hole", now, 1.0), np.eye(4))
    with pytest.raises(NotSeen, match="did not see the hole"):
        require_sighting(None, "hole", now, 1.0)
    with pytest.raises(NotSeen, match=r"did not see the hole \(saw other ids\)"):
        require_sighting(Sighting(False, None, now, "saw other ids"), "hole", now, 1.0)
    with pytest.raises(NotSeen, match="old"):
        require_sighting(Sighting(True, np.eye(4), now - 5), "hole", now, 1.0)
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(NotSeen, match="rotation"):
        require_sighting(Sighting(True, bad, now), "part", now, 1.0)
    nan = np.eye(4)
    nan[0, 3] = np.nan
    with pytest.raises(NotSeen, match="finite"):
        require_sighting(Sighting(True, nan, now), "part", now, 1.0)


def test_sensor_direction_follows_the_tool():
    down = to_ur(se3(np.diag([1.0, -1.0, -1.0]), (0, 0, 0.5)))
    d = sensor_direction(down, (0, 0, 1), np.eye(3))
    assert np.allclose(d, (0, 0, -1))


async def test_guarded_move_stops_on_contact():
    cell = DoubleCell(rate=10.0, contacts_mm={("idle", 0): 3.0})
    arm = ArmDouble(cell, to_ur(se3(np.diag([1.0, -1.0, -1.0]), (0, 0, 0.5))))
    ft = FTDouble(cell, arm)
    trip = await guarded_move(
        arm,
        ft,
        name="down",
        guard=Guard(threshold_n=2.0, samples=3, hysteresis_n=0.5),
        move_dir_base=(0, 0, -1),
        measure_dir_base=None,
        speed_mm_s=10.0,
        max_travel_mm=20.0,
        accel_m_s2=0.5,
        r_tool_sensor=np.eye(3),
    )
    assert trip.guard == "down" and trip.value_n >= 2.0
    assert trip.travelled_mm > 3.0
    assert cell.commands() == ["tare", "move_until"]


def _down_untripped(**kw):
    """A downward guarded move on the doubles with no contact anywhere: (cell, the move)."""
    cell = DoubleCell(rate=10.0, contacts_mm={})
    arm = ArmDouble(cell, to_ur(se3(np.diag([1.0, -1.0, -1.0]), (0, 0, 0.5))))
    ft = FTDouble(cell, arm)
    args = dict(
        name="edge_search",
        guard=Guard(threshold_n=3.0),
        move_dir_base=(0, 0, -1),
        measure_dir_base=None,
        speed_mm_s=50.0,
        max_travel_mm=5.0,
        accel_m_s2=0.5,
        r_tool_sensor=np.eye(3),
    )
    return cell, guarded_move(arm, ft, **{**args, **kw})


async def test_guarded_move_that_never_trips_names_guard_threshold_and_max():
    cell, move = _down_untripped()
    with pytest.raises(GuardNotTripped) as ei:
        await move
    e = ei.value
    assert e.guard == "edge_search" and e.threshold_n == 3.0 and e.max_seen_n == 0.0
    assert "edge_search" in str(e) and "3.00 N" in str(e)
    assert cell.commands("arm") == ["move_until"]


async def test_a_silent_sensor_during_a_guarded_move_is_the_sensors_fault_not_a_guard_miss():
    """The FT 300's stale-data error is a ``TimeoutError``: it must come out as itself (the
    device and the cause named), with the arm stopped, not as the guard's budget running out."""
    cell, move = _down_untripped(speed_mm_s=10.0, max_travel_mm=20.0)
    cell.ft_error = FTStaleData("no valid FT 300 frame for 0.10 s")
    with pytest.raises(FTStaleData, match="no valid FT 300 frame"):
        await move
    assert cell.commands("arm") == ["move_until", "stop"]


# The part's weight on the wrist (``executive.weight``): a part that slipped near the hole and
# stands on the floor between the pads leaves the 2F reporting its object held (issue 16).

WEIGHT_N = 0.02 * 9.81  # the card's


def _weight_left(static_n: float = WEIGHT_N, **kw):
    """A downward search, the part hanging at the tare; ``static_n`` up on the tool from then on
    (its weight gone: the reaction of nothing but the floor under a part no longer held)."""
    args = dict(name="contact_down", speed_mm_s=5.0, max_travel_mm=24.0, fast_speed_mm_s=30.0)
    # 20 mm fast: 33 of the doubles' samples (a window is 20)
    cell, move = _down_untripped(**{**args, "fast_mm": 20.0, **kw}, part_weight_n=WEIGHT_N)
    cell.static_force_n = (0.0, 0.0, static_n)
    return cell, move


async def test_the_weight_gone_at_an_untripped_end_names_the_part_not_the_guard():
    cell, move = _weight_left()
    with pytest.raises(
        PartLost,
        match=r"guard 'contact_down' never tripped and the part's weight \(0.20 N\) has left",
    ):
        await move
    assert cell.commands("arm") == ["move_until", "move_until"]  # the whole search, both stages


async def test_the_weight_is_not_watched_without_a_tare_at_the_start():
    _cell, move = _weight_left(tare=False)
    with pytest.raises(GuardNotTripped):
        await move


async def test_a_press_or_no_change_is_not_the_weight_leaving():
    for static in (0.0, 0.4 * WEIGHT_N, -WEIGHT_N, WEIGHT_N + 0.6):  # a light press the last
        cell, move = _weight_left(static_n=static)
        with pytest.raises(GuardNotTripped):
            await move
        assert cell.commands("arm") == ["move_until", "move_until"]


async def test_a_contact_with_the_weight_watched_still_trips():
    cell = DoubleCell(rate=10.0, contacts_mm={("idle", 0): 3.0})
    arm = ArmDouble(cell, to_ur(se3(np.diag([1.0, -1.0, -1.0]), (0, 0, 0.5))))
    trip = await guarded_move(
        arm,
        FTDouble(cell, arm),
        name="contact_down",
        guard=Guard(threshold_n=2.0, samples=3, hysteresis_n=0.5),
        move_dir_base=(0, 0, -1),
        measure_dir_base=None,
        speed_mm_s=5.0,
        max_travel_mm=12.0,
        accel_m_s2=0.5,
        r_tool_sensor=np.eye(3),
        fast_mm=10.0,
        fast_speed_mm_s=30.0,
        part_weight_n=WEIGHT_N,
    )
    assert trip.value_n >= 2.0 and 3.0 < trip.travelled_mm < 10.0  # in the fast stage


def test_a_noisy_sensor_claims_no_light_part_gone():
    rng = np.random.default_rng(3)
    quiet, noisy = (WeightWatch(WEIGHT_N, (0, 0, 1)) for _ in range(2))
    for _ in range(WINDOW):
        quiet.update(ws(-WEIGHT_N + rng.normal(0, 0.1)))
        noisy.update(ws(-WEIGHT_N + rng.normal(0, 2.0)))
    assert quiet.gone() and not noisy.gone()
    short = WeightWatch(WEIGHT_N, (0, 0, 1))
    for _ in range(WINDOW - 1):
        short.update(ws(-WEIGHT_N))
    assert not short.gone()  # not before a whole window
