"""The real drivers as the executive's ports.

The 2F gripper (``sdi_hw.drivers.robotiq.gripper.Gripper``), the FT 300
(``sdi_hw.drivers.robotiq.ft300.FT300``) and the tag locator
(``sdi_hw.drivers.camera.locate.TagLocator``) fit their ports as they are. The arm's motion
API fits too (same argument names and units; a guarded move that never trips raises the
core's ``GuardNotTripped``); ``UrArm`` adds only what the port asks beyond the driver:
``safety_fault``, ``restart_if_stopped`` and ``servo_period_s``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from sdi_hw.executive.health import HealthLimits, driver_monitors
from sdi_hw.executive.ports import Devices, GuardResultLike, Pose, VisionPort

if TYPE_CHECKING:
    from sdi_hw.drivers.camera.camera import Camera
    from sdi_hw.drivers.robotiq.ft300 import FT300
    from sdi_hw.drivers.robotiq.gripper import Gripper
    from sdi_hw.drivers.ur.arm import Arm


class UrArm:
    """``sdi_hw.drivers.ur.arm.Arm`` as an ``ArmPort``: the motion calls pass straight on."""

    def __init__(self, arm: Arm) -> None:
        self.arm = arm

    def tcp_pose(self) -> Pose:
        return [float(v) for v in self.arm.tcp_pose()]

    def safety_fault(self) -> str | None:
        if self.arm.emergency_stopped.is_set():
            return "emergency stop"
        if self.arm.protective_stopped.is_set():
            return "protective stop"
        return None

    async def restart_if_stopped(self) -> bool:
        return await self.arm.restart_program_if_stopped()

    @property
    def servo_period_s(self) -> float:
        # Arm.servo_path sends one pose per RTDE state it receives.
        return 1.0 / self.arm.rtde.frequency_hz

    def speed_fraction(self) -> float:
        return float(self.arm.state().speed_scaling)

    async def move_l(self, pose: Pose, speed_m_s: float, accel_m_s2: float) -> Any:
        return await self.arm.move_l(pose, speed_m_s, accel_m_s2)

    async def move_until(
        self,
        direction: Sequence[float],
        speed_m_s: float,
        samples: Any,
        condition: Callable[[Any], bool],
        *,
        max_distance_m: float,
        accel_m_s2: float,
    ) -> GuardResultLike:
        return await self.arm.move_until(
            direction,
            speed_m_s,
            samples,
            condition,
            max_distance_m=max_distance_m,
            accel_m_s2=accel_m_s2,
        )

    async def servo_path(self, poses: Sequence[Pose]) -> Any:
        return await self.arm.servo_path(poses)

    async def servo_follow(self, next_pose: Callable[[], Pose | None], limit_s: float) -> Any:
        return await self.arm.servo_follow(next_pose, limit_s)

    async def stop(self, decel_m_s2: float) -> Any:
        return await self.arm.stop(decel_m_s2)

    async def force_mode(
        self,
        wrench: Sequence[float],
        selection: Sequence[int],
        *,
        time_s: float,
        frame: Sequence[float],
        limits: Sequence[float],
        damping: float,
    ) -> Any:
        return await self.arm.force_mode(
            wrench, selection, time_s=time_s, frame=frame, limits=limits, damping=damping
        )

    async def end_force_mode(self) -> Any:
        return await self.arm.end_force_mode()


def devices_from_drivers(
    arm: Arm,
    gripper: Gripper,
    ft: FT300,
    locator: VisionPort,
    *,
    camera: Camera | None = None,
    limits: HealthLimits | None = None,
) -> Devices:
    """The four connected drivers as the executive's ``Devices``, with their health monitors
    (``sdi_hw.executive.health``; the camera's when ``camera`` is given)."""
    health = driver_monitors(arm, gripper, ft, camera, limits)
    return Devices(arm=UrArm(arm), gripper=gripper, ft=ft, vision=locator, health=health)
