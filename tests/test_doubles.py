"""The executive's test doubles (``tests/doubles``) keep to the ports' documented behaviour."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest
from doubles import ArmDouble, DoubleCell, FTDouble, GripperDouble, plan_for

from sdi_hw.errors import GuardNotTripped
from sdi_hw.executive.trajectory import to_ur
from sdi_hw.geometry import TaskFrame, se3


async def test_arm_double_guarded_move_stops_on_condition_and_on_distance():
    cell = DoubleCell(rate=100.0)
    arm = ArmDouble(cell, [0, 0, 0.5, 0, 0, 0])
    ft = FTDouble(cell, arm)
    sub = ft.subscribe()
    res = await arm.move_until(
        [0, 0, -1],
        0.01,
        sub,
        lambda s: arm.travelled_mm() > 5.0,
        max_distance_m=0.1,
        accel_m_s2=1.0,
    )
    z = res.final_pose[2]
    assert z < 0.495 and arm.tcp_pose()[2] == z  # stopped: no more travel
    with pytest.raises(GuardNotTripped):
        await arm.move_until(
            [0, 0, -1], 0.01, sub, lambda s: False, max_distance_m=0.002, accel_m_s2=1.0
        )
    sub.close()
    assert cell.commands("arm") == ["move_until", "move_until"]


async def test_ft_double_reports_reaction_in_sensor_frame():
    cell = DoubleCell(rate=100.0)
    # Tool pointing down (z_tool = -z_base): a reaction along +z_base is -z in the sensor.
    arm = ArmDouble(cell, to_ur(se3(np.diag([1.0, -1.0, -1.0]), (0, 0, 0.5))))
    cell.contacts_mm = {("idle", 0): 1.0}
    ft = FTDouble(cell, arm)
    sub = ft.subscribe()
    res = await arm.move_until(
        [0, 0, -1],
        0.01,
        sub,
        lambda s: abs(s.force[2]) > 2.0,
        max_distance_m=0.1,
        accel_m_s2=1.0,
    )
    sub.close()
    assert res.sample.force[2] < -2.0 and abs(res.sample.force[0]) < 1e-9
    cell.ft_error = RuntimeError("stale")
    sub = ft.subscribe()
    with pytest.raises(RuntimeError, match="stale"):
        await anext(sub)
    assert (await anext(sub)).t_host > 0  # goes on after reporting once
    sub.close()


async def test_double_failure_injection_and_blocking():
    cell = DoubleCell()
    grip = GripperDouble(cell)
    cell.fail[("gripper", "move")] = RuntimeError("modbus timeout")
    with pytest.raises(RuntimeError, match="modbus"):
        await grip.move(10, 50, 20)
    cell.block_from = "grasp"
    cell.on_state("grasp")
    task = asyncio.create_task(grip.move(10, 50, 20))
    async with asyncio.timeout(2):
        await cell.blocked.wait()
    task.cancel()
    await asyncio.gather(task, return_exceptions=True)
    assert task.cancelled()


def test_plan_double_matches_the_documented_geometry():
    from sdi_hw.config import load_scenario

    p = plan_for(load_scenario("card"))
    w0 = p.path[0]
    assert (w0.primitive, w0.theta_deg, w0.psi_deg) == ("tilt", 90.0, 0.0)
    assert w0.opening_mm == pytest.approx(5.0)  # d(0) = t
    frame = TaskFrame.level((0, 0, 0), 0.0)
    t = p.tcp_pose(w0, frame)
    # At θ = 90°, ψ = 0 the fingers point straight down and finger #1 → #2 is +x.
    assert np.allclose(t[:3, 2], (0, 0, -1)) and np.allclose(t[:3, 0], (1, 0, 0), atol=1e-12)
    assert np.allclose(np.cross(t[:3, 0], t[:3, 1]), t[:3, 2])
