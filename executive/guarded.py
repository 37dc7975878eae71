"""Force-guarded linear moves: start a Cartesian velocity, watch the wrench, stop on a trip.

The sensor is tared first (the move is linear, so the gravity load on the sensor stays what it
was at the tare), the guard measures along a direction in the sensor frame, and the move has a
time budget from its distance budget; running out of it raises ``GuardTimeout`` naming the
guard, its threshold and the largest reading seen.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import dataclass

import numpy as np

from executive.errors import ExecutiveError, GuardTimeout
from executive.guards import ForceGuard, unit
from executive.ports import ArmPort, ForceSensorPort, WrenchSample
from executive.trajectory import to_matrix
from sdi_hw.config.task import Guard

#: Extra time a guarded move may run beyond distance/speed plus its ramp: covers the
#: controller's start latency and one late sample, and costs at most speed × 0.25 s of travel.
GUARD_SLACK_S = 0.25

#: Deceleration for stops at the end of a guarded move (m/s²): firm but within the UR's
#: default tool acceleration limits.
GUARD_STOP_DECEL_M_S2 = 2.0


@dataclass(frozen=True)
class GuardTrip:
    """Where and when a guarded move stopped."""

    guard: str
    sample: WrenchSample
    value_n: float
    tcp_pose: list[float]
    travelled_mm: float
    elapsed_s: float


@contextlib.asynccontextmanager
async def subscription(ft: ForceSensorPort) -> AsyncIterator[AsyncIterator[WrenchSample]]:
    """A wrench subscription that is closed however the block ends."""
    stream = ft.samples()
    try:
        yield stream
    finally:
        aclose = getattr(stream, "aclose", None)
        if aclose is not None:
            await aclose()


def sensor_direction(
    tcp_pose: Sequence[float], direction_base: Sequence[float], r_tool_sensor: np.ndarray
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
    move_dir_base: Sequence[float],
    measure_dir_base: Sequence[float] | None,
    speed_mm_s: float,
    max_travel_mm: float,
    accel_m_s2: float,
    r_tool_sensor: np.ndarray,
    on_sample: Callable[[WrenchSample], None] | None = None,
) -> GuardTrip:
    """Move along ``move_dir_base`` until ``guard`` trips; stop the arm; return the trip.

    ``measure_dir_base`` is the reaction the guard expects (None: against the motion).
    """
    move = unit(move_dir_base)
    measure = -move if measure_dir_base is None else unit(measure_dir_base)
    start_pose = [float(v) for v in arm.tcp_pose()]
    fg = ForceGuard.from_config(name, guard, sensor_direction(start_pose, measure, r_tool_sensor))
    await ft.tare()
    speed = speed_mm_s / 1e3
    budget_s = max_travel_mm / speed_mm_s + speed / accel_m_s2 + GUARD_SLACK_S
    t0 = time.monotonic()
    async with subscription(ft) as stream:
        await arm.speed_l([*(move * speed), 0.0, 0.0, 0.0], accel_m_s2)
        try:
            async with asyncio.timeout(budget_s):
                async for s in stream:
                    if on_sample is not None:
                        on_sample(s)
                    if fg.update(s):
                        break
                else:
                    raise ExecutiveError(f"guard {name!r}: the wrench stream ended")
        except TimeoutError:
            await arm.stop(GUARD_STOP_DECEL_M_S2)
            raise GuardTimeout(
                name, guard.threshold_n, max(fg.max_seen_n, 0.0), time.monotonic() - t0
            ) from None
        except ExecutiveError:
            await arm.stop(GUARD_STOP_DECEL_M_S2)
            raise
    await arm.stop(GUARD_STOP_DECEL_M_S2)
    end_pose = [float(v) for v in arm.tcp_pose()]
    travelled = float(np.linalg.norm(np.subtract(end_pose[:3], start_pose[:3]))) * 1e3
    assert fg.tripped_at is not None
    return GuardTrip(
        guard=name,
        sample=fg.tripped_at,
        value_n=fg.value(fg.tripped_at),
        tcp_pose=end_pose,
        travelled_mm=travelled,
        elapsed_s=time.monotonic() - t0,
    )
