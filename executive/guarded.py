"""Force-guarded linear moves: the arm's ``move_until`` fed by our force guard.

The sensor is tared first (the move is linear, so the gravity load on the sensor stays what it
was at the tare); the guard measures along a direction in the sensor frame; the arm stops in
the same loop step as the tripping sample. A guard that never trips (distance used up, or the
move outran its time budget) raises the core's ``GuardNotTripped`` naming the guard, its
threshold and the largest reading seen.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from sdi_hw.config.task import Guard
from sdi_hw.errors import GuardNotTripped
from sdi_hw.executive.errors import ExecutiveError
from sdi_hw.executive.guards import ForceGuard, unit
from sdi_hw.executive.ports import (
    ArmPort,
    ForceSensorPort,
    GuardResultLike,
    SubscriptionLike,
    WrenchLike,
    slowed_by,
)
from sdi_hw.executive.slider_time import slider_timeout
from sdi_hw.executive.trajectory import to_matrix
from sdi_hw.executive.weight import WeightWatch

#: Extra time a guarded move may run beyond distance/speed plus its ramp before the executive
#: stops it itself (a backstop behind the arm's own distance limit): controller start latency
#: and one late sample.
GUARD_SLACK_S = 0.5

#: Deceleration for the stop after a backstop timeout (m/s²): firm but within the UR's
#: default tool acceleration limits.
GUARD_STOP_DECEL_M_S2 = 2.0


@dataclass(frozen=True)
class GuardTrip:
    """Where and when a guarded move stopped."""

    guard: str
    sample: Any
    value_n: float
    tcp_pose: list[float]
    travelled_mm: float
    elapsed_s: float


def _distance_mm(a: Sequence[float], b: Sequence[float]) -> float:
    d = np.asarray(b, float)[:3] - np.asarray(a, float)[:3]
    return float(np.linalg.norm(d)) * 1e3


def guard_not_tripped(
    guard: str, threshold_n: float, max_seen_n: float, after_s: float
) -> GuardNotTripped:
    """The error of a force guard that never tripped, naming it, its threshold, the largest
    reading and how long it watched."""
    return GuardNotTripped(
        f"guard {guard!r} never tripped: threshold {threshold_n:.2f} N, "
        f"largest reading {max_seen_n:.2f} N in {after_s:.2f} s",
        guard=guard,
        threshold_n=threshold_n,
        max_seen_n=max_seen_n,
        after_s=after_s,
    )


@contextlib.contextmanager
def subscription(ft: ForceSensorPort) -> Iterator[SubscriptionLike]:
    """A wrench subscription that is closed however the block ends."""
    sub = ft.subscribe()
    try:
        yield sub
    finally:
        sub.close()


def sensor_direction(
    tcp_pose: Sequence[float], direction_base: ArrayLike, r_tool_sensor: np.ndarray
) -> np.ndarray:
    """A base-frame direction in the sensor frame, at the current tool orientation."""
    r_base_sensor = to_matrix(tcp_pose)[:3, :3] @ r_tool_sensor
    return r_base_sensor.T @ unit(direction_base)


async def guarded_move(
    arm: ArmPort,
    ft: ForceSensorPort,
    *,
    name: str,
    guard: Guard,
    move_dir_base: ArrayLike,
    measure_dir_base: ArrayLike | None,
    speed_mm_s: float,
    max_travel_mm: float,
    accel_m_s2: float,
    r_tool_sensor: np.ndarray,
    on_sample: Callable[[WrenchLike], None] | None = None,
    tare: bool = True,
    fast_mm: float = 0.0,
    fast_speed_mm_s: float | None = None,
    part_weight_n: float | None = None,
) -> GuardTrip:
    """Move along ``move_dir_base`` until ``guard`` trips; return the trip.

    ``measure_dir_base`` is the reaction the guard expects (None: against the motion).
    ``tare=False`` keeps the last zero (a second linear move at the same orientation).
    ``fast_mm`` > 0: the first ``fast_mm`` (free space, short of the expected contact) at
    ``fast_speed_mm_s``, then the rest at ``speed_mm_s``. The guard watches both stages (one
    tare, one count): a contact in the fast stage ends the move there, with the larger press
    of the higher speed. The press after a trip grows with the speed at contact (the guard
    reacts a few samples late), so only the stretch where no contact is expected goes fast.
    ``part_weight_n``: the part hangs in the fingers at the tare; its weight gone from the
    wrist at an untripped end (``WeightWatch``) names the miss ``PartLost``.
    """
    move = unit(move_dir_base)
    measure = -move if measure_dir_base is None else unit(measure_dir_base)
    start_pose = [float(v) for v in arm.tcp_pose()]
    fg = ForceGuard.from_config(name, guard, sensor_direction(start_pose, measure, r_tool_sensor))
    if tare:
        await ft.tare()
    fast_mm = min(max(fast_mm, 0.0), max_travel_mm)
    if fast_speed_mm_s is None or fast_speed_mm_s <= speed_mm_s:
        fast_mm = 0.0
    weight = None
    if part_weight_n is not None and tare:
        down = sensor_direction(start_pose, (0.0, 0.0, -1.0), r_tool_sensor)
        weight = WeightWatch(part_weight_n, down)

    def condition(s: WrenchLike) -> bool:
        if on_sample is not None:
            on_sample(s)
        if weight is not None:
            weight.update(s)
        return fg.update(s)

    t0 = time.monotonic()

    def not_tripped() -> Exception:
        if weight is not None and weight.gone():
            return weight.error(name)
        return guard_not_tripped(
            name, guard.threshold_n, max(fg.max_seen_n, 0.0), time.monotonic() - t0
        )

    async def stage(sub: SubscriptionLike, mm_s: float, travel_mm: float) -> GuardResultLike | None:
        """One stage of the search; None when the arm covered ``travel_mm`` untripped."""
        speed = mm_s / 1e3
        motion_s = travel_mm / mm_s + speed / accel_m_s2
        try:
            async with slider_timeout(partial(slowed_by, arm), motion_s + GUARD_SLACK_S) as budget:
                return await arm.move_until(
                    [float(v) for v in move],
                    speed,
                    sub,
                    condition,
                    max_distance_m=travel_mm / 1e3,
                    accel_m_s2=accel_m_s2,
                )
        except GuardNotTripped:
            return None
        except TimeoutError:
            await arm.stop(GUARD_STOP_DECEL_M_S2)
            if budget.expired():
                raise not_tripped() from None
            raise  # a device's own timeout (the FT 300 silent, a command unanswered)

    with subscription(ft) as sub:
        res = None
        if fast_mm > 0:
            res = await stage(sub, float(fast_speed_mm_s or speed_mm_s), fast_mm)
        if res is None:
            done_mm = _distance_mm(start_pose, arm.tcp_pose())
            rest_mm = max_travel_mm - done_mm
            if rest_mm <= 0:
                raise not_tripped()
            res = await stage(sub, speed_mm_s, rest_mm)
            if res is None:
                raise not_tripped()
    end_pose = [float(v) for v in np.asarray(res.final_pose, float)]
    travelled = _distance_mm(start_pose, end_pose)
    tripped = fg.tripped_at if fg.tripped_at is not None else res.sample
    return GuardTrip(
        guard=name,
        sample=tripped,
        value_n=fg.value(tripped),
        tcp_pose=end_pose,
        travelled_mm=travelled,
        elapsed_s=time.monotonic() - t0,
    )


async def relieve(
    arm: ArmPort,
    ft: ForceSensorPort,
    trip: GuardTrip,
    *,
    guard: Guard,
    move_dir_base: ArrayLike,
    measure_dir_base: ArrayLike | None,
    release_n: float,
    speed_mm_s: float,
    max_travel_mm: float,
    accel_m_s2: float,
    r_tool_sensor: np.ndarray,
) -> GuardTrip:
    """Back off after ``trip`` (against its motion) until the reading is down to
    ``release_n``: the press left by the guard's reaction time, which on a stiff contact is
    several times the threshold and would stay in every pose computed from the trip (no new
    tare: the zero of the guarded move still holds)."""
    back = -unit(move_dir_base)
    measure = -unit(move_dir_base) if measure_dir_base is None else unit(measure_dir_base)
    start_pose = [float(v) for v in arm.tcp_pose()]
    fg = ForceGuard.from_config(
        trip.guard, guard, sensor_direction(start_pose, measure, r_tool_sensor)
    )
    last: list[WrenchLike] = []

    def released(s: WrenchLike) -> bool:
        last[:] = [s]
        return fg.value(s) <= release_n

    t0 = time.monotonic()
    speed = speed_mm_s / 1e3
    motion_s = max_travel_mm / speed_mm_s + speed / accel_m_s2
    budget: asyncio.Timeout | None = None
    with subscription(ft) as sub:
        try:
            async with slider_timeout(partial(slowed_by, arm), motion_s + GUARD_SLACK_S) as budget:
                res = await arm.move_until(
                    [float(v) for v in back],
                    speed,
                    sub,
                    released,
                    max_distance_m=max_travel_mm / 1e3,
                    accel_m_s2=accel_m_s2,
                )
        except (GuardNotTripped, TimeoutError) as exc:
            if isinstance(exc, TimeoutError):
                await arm.stop(GUARD_STOP_DECEL_M_S2)
                if budget is None or not budget.expired():
                    raise  # a device's own timeout, not the back-off's
            seen = fg.value(last[0]) if last else float("nan")
            raise ExecutiveError(
                f"guard {trip.guard!r}: the press did not come down to {release_n:.2f} N "
                f"within {max_travel_mm:.1f} mm of backing off (last reading {seen:.2f} N)"
            ) from None
    end_pose = [float(v) for v in np.asarray(res.final_pose, float)]
    return GuardTrip(
        guard=trip.guard,
        sample=trip.sample,
        value_n=trip.value_n,
        tcp_pose=end_pose,
        travelled_mm=trip.travelled_mm
        - float(np.linalg.norm(np.subtract(end_pose[:3], start_pose[:3]))) * 1e3,
        elapsed_s=trip.elapsed_s + time.monotonic() - t0,
    )
