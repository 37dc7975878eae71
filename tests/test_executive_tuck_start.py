"""The tuck's stream starts where tilt2 (and the dry cell's spring push) left the arm, at the
tuck's rate: no jump over its first planned step (doubles, the real planner)."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest
from doubles import ListSink, default_cell, devices_for
from scipy.spatial.transform import Rotation

from sdi_hw.config import load_scenario
from sdi_hw.executive.machine import Executive

SPEEDS = {
    "travel_mm_s": 500,
    "approach_mm_s": 250,
    "search_mm_s": 50,
    "tilt_deg_s": 90,
    "regrasp_deg_s": 90,
    "tuck_deg_s": 10,
}


def _steps(poses: list[list[float]]) -> tuple[np.ndarray, np.ndarray]:
    """Translation (mm) and rotation (deg) from each UR pose to the next."""
    p = np.asarray(poses, float)
    d_mm = np.linalg.norm(np.diff(p[:, :3], axis=0), axis=1) * 1e3
    r = Rotation.from_rotvec(p[:, 3:])
    d_deg = np.degrees((r[:-1].inv() * r[1:]).magnitude())
    return d_mm, d_deg


@pytest.mark.parametrize("name", ["drycell", "lego"])
async def test_the_tuck_streams_its_first_step_at_the_tuck_rate(name):
    # Before: the stream began at the planner's first tuck waypoint (the dry cell's θ 29°,
    # one step past tilt2's 30°), and its join from the arm's pose crossed that step in two
    # servo periods (~8x the tuck's speed): a 6 -> 89 N spike on the simulated dry cell.
    sc = load_scenario(name, {"speeds": SPEEDS})
    cell = default_cell(sc)
    sink = ListSink(cell)
    dev = devices_for(cell)
    streams: list[list[list[float]]] = []
    servo = dev.arm.servo_path

    async def recording(poses):
        if cell.state == "tuck":
            streams.append([dev.arm.tcp_pose(), *map(list, poses)])
        await servo(poses)

    dev.arm.servo_path = recording
    ex = Executive(dev, sc, None, sink=sink)
    try:
        async with asyncio.timeout(20.0):
            summary = await ex.run()
    finally:
        await ex.close()
    assert summary.success, summary.fault
    path = ex.plan.path
    first = next(i for i, w in enumerate(path) if w.primitive == "tuck")
    before = path[first - 1]
    seg = next(m for m in sink.topic("/executive/segment") if m["primitive"] == "tuck")
    assert seg["theta_deg"][0] == pytest.approx(before.theta_deg)
    assert seg["psi_deg"][0] == pytest.approx(before.psi_deg)
    # The first step is timed at the tuck's rate, as every later one.
    assert (
        seg["t_s"][1]
        >= max(
            abs(seg["theta_deg"][1] - seg["theta_deg"][0]),
            abs(seg["psi_deg"][1] - seg["psi_deg"][0]),
        )
        / sc.speeds.tuck_deg_s
        - 1e-9
    )
    assert streams
    for poses in streams:
        d_mm, d_deg = _steps(poses)
        # From the arm's pose on, no servo period moves more than twice the stream's usual
        # step (the join used to be ~6x it, in the first two periods).
        assert d_mm.max() <= 2.0 * np.median(d_mm) + 1e-4, (d_mm[:4], np.median(d_mm))
        assert d_deg.max() <= 2.0 * np.median(d_deg) + 1e-3, (d_deg[:4], np.median(d_deg))
