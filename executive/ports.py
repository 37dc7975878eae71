"""What the executive needs from the devices and the planner, as small Protocols.

The executive is written against these, not against ``drivers/``: the real drivers, the simulated
cell and the tests' in-process doubles all fit them. Units are in the names (``_m``, ``_mm``,
``_s``, ``_n``, ``_deg``); poses are UR poses ``[x, y, z, rx, ry, rz]`` (metres, rotation vector
in radians) in the robot base frame, with the arm's TCP at the midpoint of the fingertips; the
tool orientation follows the planner's ``tcp_pose`` (z from palm to fingertips).
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Awaitable, Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from sdi_hw.drivers.ur.limits import MIN_SPEED_FRACTION
from sdi_hw.errors import SdiError
from sdi_hw.geometry import TaskFrame

Pose = Sequence[float]


# --- force-torque sensor ----------------------------------------------------------------------


class WrenchLike(Protocol):
    """One wrist wrench in the sensor frame (``sdi_hw.drivers.robotiq.ft300.FTSample`` fits)."""

    @property
    def t_host(self) -> float:
        """``time.monotonic()`` when the sample arrived."""
        ...

    @property
    def force(self) -> tuple[float, float, float]:
        """N, tared."""
        ...

    @property
    def torque(self) -> tuple[float, float, float]:
        """N·m, tared."""
        ...


@dataclass(frozen=True, slots=True)
class WrenchSample:
    """A plain wrench sample (for doubles and tests)."""

    t_host: float
    force: tuple[float, float, float]
    torque: tuple[float, float, float] = (0.0, 0.0, 0.0)


def force_norm_n(s: WrenchLike) -> float:
    fx, fy, fz = s.force
    return float((fx * fx + fy * fy + fz * fz) ** 0.5)


class SubscriptionLike(Protocol):
    """Every sample from now on; raises the driver's stale-data / link-lost errors."""

    def __aiter__(self) -> AsyncIterator[WrenchLike]: ...

    def __anext__(self) -> Awaitable[WrenchLike]: ...

    def close(self) -> None: ...


@runtime_checkable
class ForceSensorPort(Protocol):
    """The FT 300 (``sdi_hw.drivers.robotiq.ft300.FT300`` fits as it is)."""

    @property
    def latest(self) -> WrenchLike | None:
        """The newest sample, or None before the first one."""
        ...

    def subscribe(self) -> SubscriptionLike:
        """A fresh subscription; ``close()`` it when done."""
        ...

    async def tare(self) -> Any:
        """Zero the sensor at the current load (the executive tares before each guarded move)."""
        ...


# --- arm --------------------------------------------------------------------------------------


class GuardResultLike(Protocol):
    """How a guarded move ended (``sdi_hw.drivers.ur.arm.GuardResult`` fits)."""

    @property
    def sample(self) -> Any: ...

    @property
    def final_pose(self) -> Any: ...


@runtime_checkable
class ArmPort(Protocol):
    """The UR arm. ``drivers.ur.arm.Arm`` fits through ``executive.adapters.UrArm``, which adds
    ``safety_fault`` and ``servo_period_s``."""

    def tcp_pose(self) -> Pose:
        """The latest actual TCP pose from the state stream."""
        ...

    def safety_fault(self) -> str | None:
        """None while the arm may move; else what stops it ("protective stop", "e-stop", ...)."""
        ...

    async def restart_if_stopped(self) -> bool:
        """Before a retry: start the arm's control program again if a stop replaced it
        (True if it did)."""
        ...

    @property
    def servo_period_s(self) -> float:
        """``servo_path`` takes one pose per this period (the RTDE state period)."""
        ...

    def speed_fraction(self) -> float:
        """How fast the controller runs motions now, 0..1 (the pendant's speed slider, RTDE
        ``speed_scaling``): the executive's motion budgets and state deadlines stretch by it."""
        ...

    async def move_l(self, pose: Pose, speed_m_s: float, accel_m_s2: float) -> Any:
        """Linear move to ``pose``; returns when the arm has arrived (raises on a fault)."""
        ...

    async def move_until(
        self,
        direction: Sequence[float],
        speed_m_s: float,
        samples: AsyncIterator[Any],
        condition: Callable[[Any], bool],
        *,
        max_distance_m: float,
        accel_m_s2: float,
    ) -> GuardResultLike:
        """Guarded move: along ``direction`` until ``condition(sample)``; the arm is stopped
        at once when it holds. Raises ``sdi_hw.errors.GuardNotTripped`` when the distance
        (or the samples) ran out first, with the arm stopped."""
        ...

    async def servo_path(self, poses: Sequence[Pose]) -> Any:
        """Stream ``poses`` one per ``servo_period_s``; returns when the last one is reached."""
        ...

    async def servo_follow(self, next_pose: Callable[[], Pose | None], limit_s: float) -> Any:
        """Stream ``next_pose()`` one per ``servo_period_s`` until it gives None (a path
        decided as it goes), at most ``limit_s``; then stop."""
        ...

    async def stop(self, decel_m_s2: float) -> Any:
        """Decelerate to rest now (returns when the controller has taken the stop); ends
        force mode too."""
        ...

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
        """Comply along the ``selection`` axes of the task frame ``frame`` (a pose in the base
        frame) so as to apply ``wrench`` there, at most at ``limits`` (m/s, rad/s), until
        ``end_force_mode`` or ``time_s``; returns once the controller has taken it."""
        ...

    async def end_force_mode(self) -> Any:
        """Stiff again where the arm is."""
        ...


def slowed_by(arm: ArmPort) -> float:
    """How much longer than planned a motion takes now (≥ 1): the controller's speed slider.
    1 when the arm has no fresh state to tell (the motion itself then fails on the link)."""
    try:
        fraction = float(arm.speed_fraction())
    except SdiError:
        return 1.0
    # The driver's floor (x20): below it (a paused program reads 0) budgets stay those of 5 %.
    return 1.0 / min(1.0, max(fraction, MIN_SPEED_FRACTION))


# --- gripper ----------------------------------------------------------------------------------

GripEnd = Literal["reached", "object_closing", "object_opening", "stopped"]


class GripOutcomeLike(Protocol):
    """How a gripper move ended (``sdi_hw.drivers.robotiq.gripper.MoveResult`` fits)."""

    @property
    def outcome(self) -> str: ...

    @property
    def width_mm(self) -> float: ...

    @property
    def object_detected(self) -> bool: ...


@dataclass(frozen=True, slots=True)
class GripOutcome:
    """A plain gripper outcome (for doubles and tests)."""

    outcome: GripEnd
    width_mm: float

    @property
    def object_detected(self) -> bool:
        return self.outcome in ("object_closing", "object_opening")


@runtime_checkable
class GripperPort(Protocol):
    """The Robotiq 2F (``sdi_hw.drivers.robotiq.gripper.Gripper`` fits as it is)."""

    async def move(self, width_mm: float, speed_mm_s: float, force_n: float) -> GripOutcomeLike:
        """Move the fingers to ``width_mm`` apart; returns how the move ended."""
        ...

    async def aim(self, width_mm: float, speed_mm_s: float, force_n: float) -> GripOutcomeLike:
        """A new target and the status back, in one exchange, without waiting for the move
        (outcome ``moving`` until the fingers stop)."""
        ...

    async def stop(self) -> Any:
        """Hold where the fingers are now (never opens)."""
        ...


# --- camera -----------------------------------------------------------------------------------


class LocatedLike(Protocol):
    """A camera result (``sdi_hw.drivers.camera.locate.Located`` fits): seen or why not."""

    @property
    def seen(self) -> bool: ...

    @property
    def reason(self) -> str: ...

    @property
    def t_base_body(self) -> NDArray[np.float64] | None: ...

    @property
    def stamp(self) -> float:
        """``time.monotonic()`` of the (newest) frame used."""
        ...


@dataclass(frozen=True, slots=True)
class Sighting:
    """A plain camera result (for doubles and tests)."""

    seen: bool
    t_base_body: NDArray[np.float64] | None
    stamp: float
    reason: str = ""


@runtime_checkable
class VisionPort(Protocol):
    """The webcam with AprilTags (``sdi_hw.drivers.camera.locate.TagLocator`` fits as it is).

    Body frames (base frame, metres; set each tag's ``body_in_tag`` in the camera config to
    match): the *part* frame has its origin at the middle of the part's top edge as it
    stands in the holder, z along the part upwards and x along the normal of the face
    finger #1 must touch (the part's "upper face" of the planar model). The *hole* frame is
    ``sdi_hw.geometry.hole_pose_matrix``'s: origin at the corner G, x along the floor into the
    hole, z out of the hole.
    """

    async def locate_part(self) -> LocatedLike: ...

    async def locate_hole(self) -> LocatedLike: ...

    async def locate_placed(self) -> tuple[LocatedLike, LocatedLike]:
        """The last look, after the release: the part and the hole, from the same frames
        (their relative pose is free of the camera's hand-eye error)."""
        ...


# --- plan -------------------------------------------------------------------------------------


class WaypointLike(Protocol):
    """One configuration of the plan's path (``sdi_hw.planner.Waypoint`` fits)."""

    @property
    def primitive(self) -> str: ...

    @property
    def theta_deg(self) -> float: ...

    @property
    def psi_deg(self) -> float: ...

    @property
    def opening_mm(self) -> float: ...


class PlanLike(Protocol):
    """What the executive reads from ``sdi_hw.planner.Plan``."""

    @property
    def feasible(self) -> bool: ...

    @property
    def reason(self) -> str: ...

    @property
    def delta0_mm(self) -> float: ...

    @property
    def theta0_deg(self) -> float: ...

    @property
    def eps1_deg(self) -> float: ...

    @property
    def eps2_deg(self) -> float: ...

    @property
    def path(self) -> Sequence[WaypointLike]: ...

    def tcp_pose(self, w: Any, frame: TaskFrame, /) -> NDArray[np.float64]:
        """4×4 TCP pose in the base frame for ``w``, a waypoint of this plan's own ``path``,
        with G at ``frame``'s origin."""
        ...


# --- health ---------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class RunView:
    """What a device monitor may know of the run at one moment (``Executive.run_view``).

    ``holding``: the part is in the fingers (from the grasp's object detection to the release's
    opening). ``grip_still``: holding, and the fingers have not been commanded since the grasp
    closed them (no move in flight), so the 2F's object status is the grasp's. ``held_at``:
    ``time.monotonic()`` when the hold began. ``part_min_width_mm``: fingers reported closer
    than this while holding have closed through where the part must be."""

    state: str
    holding: bool = False
    grip_still: bool = False
    held_at: float = 0.0
    part_min_width_mm: float = 0.0


@runtime_checkable
class DeviceMonitor(Protocol):
    """One device's link and freshness, or the part's presence, as the health watcher sees it
    (``sdi_hw.executive.health``)."""

    #: The device it watches, as faults name it ("FT 300", "2F", ...).
    device: str

    def check(self, now: float, run: RunView) -> Exception | None:
        """The error the run must fault with now, or None; cheap and synchronous."""
        ...

    async def keep_alive(self) -> None:
        """Background I/O the check needs (a status poll where the device is otherwise idle),
        until cancelled; return at once when there is none."""
        ...


@dataclass(frozen=True, slots=True)
class Devices:
    """The four devices the executive drives, and the monitors of their health (none for
    doubles that have no link to lose)."""

    arm: ArmPort
    gripper: GripperPort
    ft: ForceSensorPort
    vision: VisionPort
    health: tuple[DeviceMonitor, ...] = ()
