"""What the executive needs from the devices and the planner, as small Protocols.

The executive is written against these, not against ``drivers/``: the real drivers, the simulated
cell and the tests' in-process doubles all fit them. Units are in the names (``_m``, ``_mm``,
``_s``, ``_n``, ``_deg``); poses are UR poses ``[x, y, z, rx, ry, rz]`` (metres, rotation vector
in radians) in the robot base frame, with the arm's TCP at the midpoint of the fingertips and
the tool frame of the planner (z from palm to fingertips, x from finger #1 to finger #2).
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Sequence
from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from sdi_hw.geometry import TaskFrame

Pose = Sequence[float]


# --- force-torque sensor ----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class WrenchSample:
    """One wrist wrench in the sensor frame, with the time it was taken (monotonic seconds)."""

    t_s: float
    force_n: tuple[float, float, float]
    torque_nm: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def force_norm_n(self) -> float:
        fx, fy, fz = self.force_n
        return float((fx * fx + fy * fy + fz * fz) ** 0.5)


@runtime_checkable
class ForceSensorPort(Protocol):
    """The FT 300: a stream of samples, the latest one, and a software zero."""

    def latest(self) -> WrenchSample | None:
        """The newest sample, or None before the first one."""
        ...

    def samples(self) -> AsyncIterator[WrenchSample]:
        """A fresh subscription: every sample from now on until the iterator is closed.

        It raises (a driver error) when the stream goes stale or the port drops.
        """
        ...

    async def tare(self) -> None:
        """Zero the sensor at the current load (the executive tares before each guarded move)."""
        ...


# --- arm --------------------------------------------------------------------------------------


@runtime_checkable
class ArmPort(Protocol):
    """The UR arm, through its driver's command mailbox."""

    def tcp_pose(self) -> Pose:
        """The latest actual TCP pose from the state stream."""
        ...

    def safety_fault(self) -> str | None:
        """None while the arm may move; else what stops it ("protective stop", "e-stop", ...)."""
        ...

    async def move_l(self, pose: Pose, speed_m_s: float, accel_m_s2: float) -> None:
        """Linear move to ``pose``; returns when the arm has arrived (raises on a fault)."""
        ...

    async def speed_l(self, velocity: Sequence[float], accel_m_s2: float) -> None:
        """Start a Cartesian velocity (m/s, rad/s) that lasts until ``stop`` or the next command."""
        ...

    async def servo_path(self, poses: Sequence[Pose], dt_s: float) -> None:
        """Stream ``poses`` one every ``dt_s``; returns when the last one has been reached."""
        ...

    async def stop(self, decel_m_s2: float) -> None:
        """Decelerate to rest now (returns when the controller has taken the stop)."""
        ...


# --- gripper ----------------------------------------------------------------------------------

GripEnd = Literal["reached", "object", "stopped"]


@dataclass(frozen=True, slots=True)
class GripOutcome:
    """How a gripper move ended: at the target, on an object, or stopped; and where."""

    end: GripEnd
    width_mm: float

    @property
    def object_detected(self) -> bool:
        return self.end == "object"


@runtime_checkable
class GripperPort(Protocol):
    """The Robotiq 2F."""

    async def activate(self) -> None: ...

    async def move(self, width_mm: float, speed_mm_s: float, force_n: float) -> GripOutcome:
        """Move the fingers to ``width_mm`` apart; returns how the move ended."""
        ...

    async def stop(self) -> None:
        """Hold where the fingers are now (never opens)."""
        ...


# --- camera -----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Sighting:
    """A located object: its 4×4 pose in the base frame and when the image was taken."""

    pose: NDArray[np.float64]
    t_s: float


VisionTarget = Literal["part", "hole"]


@runtime_checkable
class VisionPort(Protocol):
    """The webcam with AprilTags.

    Frames (base frame, metres): the *part* frame has its origin at the middle of the part's
    top edge as it stands in the holder, z along the part upwards and x along the normal of the
    face finger #1 must touch (the part's "upper face" of the planar model). The *hole* frame is
    ``sdi_hw.geometry.hole_pose_matrix``'s: origin at the corner G, x along the floor into the
    hole, z out of the hole.
    """

    async def locate(self, target: VisionTarget, timeout_s: float) -> Sighting | None:
        """The target's pose, or None if it was not seen within ``timeout_s``."""
        ...


# --- plan -------------------------------------------------------------------------------------


class WaypointLike(Protocol):
    primitive: str
    theta_deg: float
    psi_deg: float
    opening_mm: float


class PlanLike(Protocol):
    """What the executive reads from ``sdi_hw.planner.Plan``."""

    feasible: bool
    reason: str
    delta0_mm: float
    theta0_deg: float
    eps1_deg: float
    eps2_deg: float
    path: Sequence[WaypointLike]

    def tcp_pose(self, w: WaypointLike, frame: TaskFrame) -> NDArray[np.float64]:
        """4×4 TCP pose in the base frame for waypoint ``w`` with G at ``frame``'s origin."""
        ...


@dataclass(frozen=True, slots=True)
class Devices:
    """The four devices the executive drives."""

    arm: ArmPort
    gripper: GripperPort
    ft: ForceSensorPort
    vision: VisionPort
