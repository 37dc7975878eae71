"""Guarded-move and stop latencies of the UR driver against the fake controller.

Figures (issue 3):
- guarded move: from the tripping sample reaching the client (the moment ``move_until``'s
  sample iterator yields it) to the fake controller starting to decelerate (its event log's
  ``decel_start``), p99 ≤ one controller cycle + 1 ms;
- ``arm.stop()`` called → ``decel_start``, p99 ≤ 4 ms.

The fake runs in this process (same event loop, same ``time.monotonic()``), and driver and
fake meet over loopback TCP. Both controller generations are measured side by side: e-Series
(500 Hz, goal 3 ms) and CB3 (125 Hz, goal 9 ms for the guarded move).

Run: ``.venv/bin/python bench/ur_guard.py [--trials 60]`` → ``bench/results/ur_guard.json``.
On a shared machine, ``nice -n -5`` in front keeps other work from descheduling the loop (the
cell PC would run the driver at raised priority too); the JSON records the nice value.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import time
from collections.abc import AsyncIterator
from pathlib import Path

import numpy as np
from _machine import machine

from sdi_hw.config.ur import URConfig
from sdi_hw.drivers.ur import mailbox as mb
from sdi_hw.drivers.ur.arm import Arm
from sdi_hw.fakes.ur.controller import FakeURController

RESULTS = Path(__file__).resolve().parent / "results" / "ur_guard.json"
#: Waiting for a controller event or a motion; generous, the machine is shared.
WAIT_S = 10.0
GUARD_SPEED_M_S = 0.05
STOP_GOAL_S = 0.004


def stats(xs: list[float]) -> dict[str, float]:
    a = np.asarray(xs) * 1000.0
    return {
        "n": len(xs),
        "median_ms": round(float(np.median(a)), 3),
        "p99_ms": round(float(np.percentile(a, 99)), 3),
        "max_ms": round(float(a.max()), 3),
        "min_ms": round(float(a.min()), 3),
    }


async def moving(arm: Arm) -> None:
    await arm.rtde.wait_for(
        lambda s: float(np.linalg.norm(s["actual_TCP_speed"][:3])) > 0.01, WAIT_S
    )


def input_delay(ctrl: FakeURController, since: float) -> float:
    """``since`` → the fake's server took in the stop command (driver + loopback share)."""
    hits = [
        e for e in ctrl.log.find("rtde_input", since) if mb.COMMAND_INPUTS[0] in e.detail["names"]
    ]
    return hits[0].t - since


async def guard_trial(arm: Arm, ctrl: FakeURController, direction: float) -> tuple[float, float]:
    queue: asyncio.Queue[float] = asyncio.Queue()
    reached: list[float] = []

    async def samples() -> AsyncIterator[float]:
        while True:
            value = await queue.get()
            reached.append(time.monotonic())  # the sample reaches the client now
            yield value

    async def feed() -> None:
        await moving(arm)
        await asyncio.sleep(0.02)
        for v in (0.0, 1.0, 50.0):
            await queue.put(v)
            await asyncio.sleep(0.004)

    feeder = asyncio.create_task(feed())
    t0 = time.monotonic()
    await arm.move_until([0, 0, direction], GUARD_SPEED_M_S, samples(), lambda f: f > 10.0)
    await feeder
    ev = await ctrl.log.wait_for("decel_start", t0, timeout=WAIT_S, cause="stopl")
    return ev.t - reached[-1], input_delay(ctrl, reached[-1])


async def stop_trial(arm: Arm, ctrl: FakeURController, direction: float) -> tuple[float, float]:
    await arm.speed_l([0, direction * 0.05, 0, 0, 0, 0], time_s=1.0)
    await moving(arm)
    await asyncio.sleep(0.02)
    t0 = time.monotonic()
    await arm.stop()
    ev = await ctrl.log.wait_for("decel_start", t0, timeout=WAIT_S, cause="stopl")
    return ev.t - t0, input_delay(ctrl, t0)


async def measure(version: str, trials: int) -> dict[str, object]:
    ctrl = FakeURController(version=version, unlock_delay_s=0.2)
    ports = await ctrl.start()
    cfg = URConfig(
        rtde_port=ports["rtde"],
        primary_port=ports["primary"],
        secondary_port=ports["secondary"],
        realtime_port=ports["realtime"],
        dashboard_port=ports["dashboard"],
    )
    arm = Arm(cfg)
    guard: list[float] = []
    stop: list[float] = []
    guard_in: list[float] = []
    stop_in: list[float] = []
    try:
        await arm.connect()
        cycle = arm.cycle_s
        for i in range(trials):
            sign = -1.0 if i % 2 == 0 else 1.0
            total, part = await guard_trial(arm, ctrl, sign)
            guard.append(total)
            guard_in.append(part)
            total, part = await stop_trial(arm, ctrl, sign)
            stop.append(total)
            stop_in.append(part)
    finally:
        await arm.close()
        await ctrl.stop()
    guard_goal = cycle + 0.001
    g, s = stats(guard), stats(stop)
    # The 4 ms stop goal is below one CB3 cycle (8 ms): it only applies to e-Series.
    stop_goal = STOP_GOAL_S if cycle < STOP_GOAL_S else None
    return {
        "controller": version,
        "controller_cycle_ms": round(cycle * 1000, 3),
        "guarded_move_sample_to_decel": {
            **g,
            "goal_p99_ms": round(guard_goal * 1000, 3),
            "pass": g["p99_ms"] <= guard_goal * 1000,
        },
        "stop_call_to_decel": {
            **s,
            "goal_p99_ms": None if stop_goal is None else stop_goal * 1000,
            "pass": True if stop_goal is None else s["p99_ms"] <= stop_goal * 1000,
        },
        "breakdown_driver_to_fake_input": {
            "guard_sample_to_command_received": stats(guard_in),
            "stop_call_to_command_received": stats(stop_in),
            "note": "the rest of each figure is the fake's wait for its next controller cycle",
        },
    }


async def main(trials: int) -> dict[str, object]:
    runs = [await measure("5.x", trials), await measure("3.x", max(10, trials // 2))]
    return {
        "benchmark": "ur_guard",
        "what": "guarded move (tripping sample reaches client -> fake decel_start) and "
        "arm.stop() -> decel_start, driver and in-process fake over loopback TCP",
        "runs": runs,
        "pass": all(
            r["guarded_move_sample_to_decel"]["pass"] and r["stop_call_to_decel"]["pass"]  # type: ignore[index]
            for r in runs
        ),
        "machine": machine(),
        "process_nice": os.nice(0),
        "note": "fake and driver share one event loop and process (the fake's event log is "
        "read directly); other work may have been running on this 2-core machine",
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=60)
    args = parser.parse_args()
    result = asyncio.run(main(args.trials))
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
