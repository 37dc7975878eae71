"""Force mode: the driver's ``Arm.force_mode`` through the control program, against the fake's
compliance (``fakes/ur/compliance.py``) in the kinematic world; the checks on bad requests."""

from __future__ import annotations

import numpy as np
import pytest
import test_ur_arm_fake
from test_ur_arm_fake import config_for

from sdi_hw.drivers.ur.arm import Arm
from sdi_hw.drivers.ur.errors import IllegalRequest
from sdi_hw.drivers.ur.force import force_request
from sdi_hw.fakes.ur.controller import FakeURController

#: The fixtures of the Arm-against-the-fake tests: a fake controller, an Arm connected to it.
ctrl = test_ur_arm_fake.ctrl
arm = test_ur_arm_fake.arm
WAIT = 10.0
#: The fingertips sit this far along the tool axis in the kinematic world.
TIP_M = 0.212


async def test_force_mode_pushes_on_the_surface_with_the_asked_force(
    ctrl: FakeURController, arm: Arm
) -> None:
    # the fingertips 5 mm above the table, away from the part
    pose = arm.tcp_pose()
    pose[:3] = [0.6, -0.25, TIP_M + 0.005]
    await arm.move_l(pose, speed_m_s=0.2, accel_m_s2=1.0)
    await arm.force_mode([0, 0, -10.0, 0, 0, 0], [0, 0, 1, 0, 0, 0], time_s=20.0, damping=0.05)
    assert ctrl.compliance.mode == "force"
    await ctrl.wait_until(arm.force_mode_active, WAIT)
    # pressed into the table until it pushes back with 10 N; x and y stay where they were
    await ctrl.wait_until(
        lambda: abs(ctrl.tcp_force[2] - 10.0) < 0.5 and abs(ctrl.tcp_twist[2]) < 1e-4, WAIT
    )
    assert ctrl.tcp_pose[:2] == pytest.approx([0.6, -0.25], abs=1e-6)
    await arm.end_force_mode()
    assert ctrl.compliance.mode is None
    await ctrl.wait_until(lambda: not arm.force_mode_active(), WAIT)
    await arm.idle()


async def test_force_mode_ends_by_itself_after_its_time(ctrl: FakeURController, arm: Arm) -> None:
    z0 = float(arm.tcp_pose()[2])
    await arm.force_mode([0, 0, 5.0, 0, 0, 0], [0, 0, 1, 0, 0, 0], time_s=0.3)
    await ctrl.wait_until(lambda: ctrl.compliance.mode == "force", WAIT)
    await ctrl.wait_until(lambda: ctrl.compliance.mode is None, WAIT)
    # nothing against it: it moved up the way it pushed, then stopped complying
    assert ctrl.tcp_pose[2] > z0
    assert any("force mode time limit" in e.detail["text"] for e in ctrl.log.find("textmsg"))
    await ctrl.wait_until(lambda: not arm.force_mode_active(), WAIT)


async def test_force_mode_in_a_task_frame_given_as_a_pose(ctrl: FakeURController, arm: Arm) -> None:
    # A task frame turned 30 deg about the base's z: its x axis is (cos 30, sin 30, 0) in the
    # base. Compliant along that axis only, pushing 5 N with nothing in the way: the TCP
    # moves along that axis and not across it (the frame reached the controller).
    a = np.radians(30.0)
    p0 = np.asarray(arm.tcp_pose()[:3], float)
    await arm.force_mode(
        [5.0, 0, 0, 0, 0, 0],
        [1, 0, 0, 0, 0, 0],
        time_s=20.0,
        frame=[0.6, -0.25, 0.3, 0.0, 0.0, float(a)],
        limits=[0.01, 0.05, 0.05, 0.3, 0.3, 0.3],
    )
    assert ctrl.compliance.frame[:3, 0] == pytest.approx([np.cos(a), np.sin(a), 0.0], abs=1e-9)
    await ctrl.wait_until(lambda: np.linalg.norm(ctrl.tcp_pose[:3] - p0) > 0.003, WAIT)
    await arm.end_force_mode()
    await ctrl.wait_until(lambda: not arm.force_mode_active(), WAIT)
    d = np.asarray(ctrl.tcp_pose[:3]) - p0
    along = float(d @ [np.cos(a), np.sin(a), 0.0])
    assert along > 0.003
    assert np.linalg.norm(d - along * np.array([np.cos(a), np.sin(a), 0.0])) < 1e-6


async def test_a_stop_ends_force_mode(ctrl: FakeURController, arm: Arm) -> None:
    await arm.force_mode([0, 0, 5.0, 0, 0, 0], [0, 0, 1, 0, 0, 0], time_s=20.0)
    await ctrl.wait_until(arm.force_mode_active, WAIT)
    await arm.stop(1.0)
    assert ctrl.compliance.mode is None
    await ctrl.wait_until(lambda: not arm.force_mode_active(), WAIT)
    z = float(ctrl.tcp_pose[2])
    await arm.idle()
    assert float(ctrl.tcp_pose[2]) == pytest.approx(z, abs=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"wrench": [0, 0, -150.0, 0, 0, 0]}, "force"),
        ({"wrench": [0, 0, 0, 20.0, 0, 0]}, "torque"),
        ({"wrench": [0, 0, float("nan"), 0, 0, 0]}, "non-finite"),
        ({"selection": [0, 0, 0, 0, 0, 0]}, "at least one"),
        ({"selection": [0, 0, 2, 0, 0, 0]}, "0/1"),
        ({"frame": "world"}, "frame"),
        ({"frame": [0.1, 0.2, 0.3, 0.0, 0.0]}, "task frame must be 6"),
        ({"frame": [0.1, 0.2, 0.3, 0.0, float("inf"), 0.0]}, "task frame has a non-finite"),
        ({"limits": [0.05, 0.05, 1.0, 0.3, 0.3, 0.3]}, "limits"),
        ({"limits": [0.05, 0.05, 0.0, 0.3, 0.3, 0.3]}, "limits"),
        ({"damping": 1.5}, "damping"),
        ({"gain_scaling": -1.0}, "gain_scaling"),
        ({"time_s": 0.0}, "time_s"),
        ({"time_s": 600.0}, "time_s"),
    ],
)
def test_bad_force_requests_are_refused(kwargs: dict, match: str) -> None:
    args = {"wrench": [0, 0, -10.0, 0, 0, 0], "selection": [0, 0, 1, 0, 0, 0], "time_s": 1.0}
    args.update(kwargs)
    with pytest.raises(IllegalRequest, match=match):
        force_request(args.pop("wrench"), args.pop("selection"), **args)


async def test_a_refused_request_sends_nothing(ctrl: FakeURController, arm: Arm) -> None:
    with pytest.raises(IllegalRequest):
        await arm.force_mode([0, 0, -500.0, 0, 0, 0], [0, 0, 1, 0, 0, 0], time_s=1.0)
    assert ctrl.compliance.mode is None
    await arm.idle()


async def test_watchdog_ends_force_mode(ctrl: FakeURController) -> None:
    a = Arm(config_for(ctrl.ports))  # the 0.5 s watchdog
    await a.connect()
    try:
        await a.force_mode([0, 0, 5.0, 0, 0, 0], [0, 0, 1, 0, 0, 0], time_s=30.0)
        await ctrl.wait_until(lambda: ctrl.compliance.mode == "force", WAIT)
        await a.program.stop_heartbeat()
        await ctrl.wait_until(lambda: ctrl.compliance.mode is None, WAIT)
        assert np.all(np.isfinite(ctrl.q))
    finally:
        await a.close()


async def test_force_mode_against_the_mujoco_physics() -> None:
    # The simulated cell's world: the fingertips pressed onto the table beside the part
    # holder until the physics pushes back with the commanded 10 N. The approach is limited to
    # 5 mm/s: the pads' contact is stiff (a few MN/m, for the grasp's accuracy) and the wrench
    # reaches the compliance a cycle or two late, so at 20 mm/s the first touch overshot past
    # the controller's 150 N force limit in some runs (a protective stop), as a rigid tool
    # driven into a table at that speed would.
    from sdi_hw.fakes.world.mujoco_world import MujocoWorld

    world = MujocoWorld("card")
    world.start()
    ctrl = FakeURController(world, unlock_delay_s=0.2)
    await ctrl.start()
    a = Arm(config_for(ctrl.ports, watchdog_s=2.0))
    try:
        await a.connect()
        await a.set_tcp([*world.scene.t_flange_tcp[:3, 3], 0.0, 0.0, 0.0])
        await a.set_payload(world.scene.tool_mass_kg, [0.0, 0.0, 0.05])
        pose = a.tcp_pose()
        pose[:3] = [0.6, -0.25, -0.045]  # the pads a few millimetres above the table
        await a.move_l(pose, speed_m_s=0.2, accel_m_s2=1.0)
        await a.force_mode(
            [0, 0, -10.0, 0, 0, 0],
            [0, 0, 1, 0, 0, 0],
            time_s=30.0,
            limits=[0.005, 0.005, 0.005, 0.3, 0.3, 0.3],
            damping=0.025,
        )
        await ctrl.wait_until(
            lambda: (
                "pad1-table" in world.snapshot().contacts
                and abs(ctrl.tcp_force[2] - 10.0) < 0.5
                and abs(ctrl.tcp_twist[2]) < 1e-4
            ),
            3 * WAIT,
        )
        assert ctrl.tcp_pose[:2] == pytest.approx([0.6, -0.25], abs=1e-6)
        assert not ctrl.log.find("protective_stop")
        await a.end_force_mode()
    finally:
        await a.close()
        await ctrl.stop()
        world.stop()
