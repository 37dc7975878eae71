"""The real drivers fit the executive's ports (checked on the classes and unconnected
instances: no device needed), and the UR adapter maps what differs."""

from __future__ import annotations

import asyncio
import inspect

import pytest

from sdi_hw.errors import GuardNotTripped
from sdi_hw.executive.adapters import UrArm
from sdi_hw.executive.ports import ArmPort, ForceSensorPort, GripperPort, VisionPort


def test_ft300_fits():
    from sdi_hw.config.robotiq import FT300Config
    from sdi_hw.drivers.robotiq.ft300 import FT300

    ft = FT300(FT300Config(port="/dev/null"))
    assert isinstance(ft, ForceSensorPort)
    assert inspect.iscoroutinefunction(FT300.tare)
    from sdi_hw.drivers.robotiq.ft300 import FTSample

    s = FTSample(1.0, (1, 2, 3, 4, 5, 6), (0,) * 6, 0)
    assert s.force == (1, 2, 3) and s.torque == (4, 5, 6) and s.t_host == 1.0


def test_gripper_fits():
    from sdi_hw.drivers.robotiq.gripper import Gripper, MoveResult

    params = inspect.signature(Gripper.move).parameters
    assert list(params)[1:4] == ["width_mm", "speed_mm_s", "force_n"]
    assert inspect.iscoroutinefunction(Gripper.move) and inspect.iscoroutinefunction(Gripper.stop)
    assert {"outcome", "width_mm"} <= set(MoveResult.__dataclass_fields__)
    assert isinstance(MoveResult.object_detected, property)
    assert issubclass(Gripper, GripperPort)


def test_tag_locator_fits():
    from sdi_hw.drivers.camera.locate import Located, TagLocator

    assert issubclass(TagLocator, VisionPort)
    assert inspect.iscoroutinefunction(TagLocator.locate_part)
    fields = set(Located.__dataclass_fields__)
    assert {"seen", "reason", "t_base_body", "stamp"} <= fields


def test_ur_arm_adapter_fits_and_maps():
    from sdi_hw.drivers.ur.arm import Arm
    from sdi_hw.drivers.ur.arm import GuardNotTripped as DriverGuardNotTripped

    for name in ("tcp_pose", "move_l", "move_until", "servo_path", "stop"):
        assert hasattr(Arm, name), name
    params = inspect.signature(Arm.move_until).parameters
    assert list(params)[1:5] == ["direction", "speed", "samples", "condition"]
    assert {"max_distance_m", "a"} <= set(params)
    for name in (
        "tcp_pose",
        "safety_fault",
        "servo_period_s",
        "move_l",
        "move_until",
        "servo_path",
        "stop",
    ):
        assert hasattr(UrArm, name) and hasattr(ArmPort, name), name

    class FakeArm:
        protective_stopped = asyncio.Event()
        emergency_stopped = asyncio.Event()

        async def move_until(self, *a, **kw):
            assert "a" in kw and "accel_m_s2" not in kw
            raise DriverGuardNotTripped("moved 0.01 m without the condition holding")

    ua = UrArm(FakeArm())  # type: ignore[arg-type]
    assert ua.safety_fault() is None
    FakeArm.protective_stopped.set()
    assert ua.safety_fault() == "protective stop"
    FakeArm.emergency_stopped.set()
    assert ua.safety_fault() == "emergency stop"

    async def go():
        with pytest.raises(GuardNotTripped, match="without the condition"):
            await ua.move_until(
                [0, 0, -1], 0.01, None, lambda s: False, max_distance_m=0.01, accel_m_s2=0.5
            )

    asyncio.run(go())
