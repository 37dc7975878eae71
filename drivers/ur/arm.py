"""The UR arm API: state, motion commands through the control program, guarded moves, recovery.

``Arm.connect()`` opens RTDE (state + mailbox inputs), the secondary interface (the control
program is uploaded there and its errors come back there) and the dashboard; it uploads
``control.script`` with a fresh session token and waits until the program reports that token.
The parts, each in its module: the program's mailbox and heartbeat (``ProgramClient``), the
safety monitor (``SafetyMonitor``), the limit checks run before anything is sent
(``MotionLimits``: ``IllegalRequest``) and protective-stop recovery. Every argument names its
unit: ``speed_m_s``, ``accel_m_s2``, ``decel_m_s2``, ``speed_rad_s``, ``time_s``.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import AsyncIterable, Callable, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from sdi_hw.config.ur import URConfig
from sdi_hw.drivers.ur import mailbox as mb
from sdi_hw.drivers.ur import servo
from sdi_hw.drivers.ur.dashboard import DashboardClient
from sdi_hw.drivers.ur.errors import (
    CommandPreempted,
    CommandTimeout,
    IllegalRequest,
    LinkLost,
    ProgramStopped,
    URError,
)
from sdi_hw.drivers.ur.force import DEFAULT_DAMPING, DEFAULT_GAIN_SCALING, force_request
from sdi_hw.drivers.ur.force import DEFAULT_LIMITS as DEFAULT_FORCE_LIMITS
from sdi_hw.drivers.ur.identify import identify_model
from sdi_hw.drivers.ur.kinematics import ArmModel
from sdi_hw.drivers.ur.limits import MIN_SPEED_FRACTION, MotionLimits, Vector, finite
from sdi_hw.drivers.ur.modes import RobotMode, RuntimeState, SafetyMode, name_of
from sdi_hw.drivers.ur.primary import PrimaryClient
from sdi_hw.drivers.ur.program_client import ACK_TIMEOUT_S, ProgramClient
from sdi_hw.drivers.ur.recovery import RECOVERY_TIMEOUT_S, recover_protective_stop
from sdi_hw.drivers.ur.rtde.client import RTDEClient
from sdi_hw.drivers.ur.safety import SafetyEvent, SafetyMonitor, fault_in
from sdi_hw.drivers.ur.script import stop_program
from sdi_hw.drivers.ur.state import STATE_OUTPUTS, ArmState
from sdi_hw.drivers.ur.stopping import send_stop
from sdi_hw.errors import GuardNotTripped

#: stop(): waiting for the arm to be at rest after the stop command (decelerating from 3 m/s at
#: 3 m/s² takes 1 s; a guarded move stops from far less).
STOP_TIMEOUT_S = 3.0
#: Longest time a short, non-motion command (set_tcp, payload, idle) may take.
QUICK_TIMEOUT_S = 1.0
#: A state older than this is stale (reading it is refused). Well above a loaded machine's
#: scheduling hiccups; a dead link is caught sooner by the RTDE client's silence timeout.
STALE_S = 0.5

T = TypeVar("T")


@dataclass(frozen=True, slots=True)
class GuardResult:
    """What ended a guarded move: the tripping sample, when it arrived, the pose then."""

    sample: Any
    tripped_at: float
    pose_at_trip: np.ndarray
    final_pose: np.ndarray


class Arm:
    """A UR arm driven through the project's control program."""

    def __init__(self, config: URConfig | None = None) -> None:
        self.config = config or URConfig()
        c = self.config
        self.rtde = RTDEClient(
            c.host,
            c.rtde_port,
            outputs=STATE_OUTPUTS,
            frequency_hz=c.frequency_hz,
            inputs={"command": mb.COMMAND_INPUTS, "heartbeat": mb.HEARTBEAT_INPUTS},
            connect_timeout_s=c.connect_timeout_s,
        )
        self.secondary = PrimaryClient(c.host, c.secondary_port, c.connect_timeout_s)
        self.dashboard = DashboardClient(c.host, c.dashboard_port, c.connect_timeout_s)
        self.safety = SafetyMonitor()
        self.program = ProgramClient(self.rtde, self.secondary, c, self.safety)
        self.limits = MotionLimits(c)
        self._connected = False

    # --- lifecycle ------------------------------------------------------------------------

    async def connect(self, upload: bool = True) -> None:
        """Open every interface, start the heartbeat and (by default) upload the program."""
        try:
            await self.rtde.connect()
            self.rtde.listeners.append(self.safety.on_state)
            await self.secondary.connect()
            self.secondary.listeners.append(self.program.on_robot_message)
            self.secondary.listeners.append(self.safety.on_robot_message)
            await self.dashboard.connect()
            version = self.rtde.controller_version
            assert version is not None  # the RTDE handshake asked for it
            self.limits.use_model(await identify_model(self.dashboard, version, self.config.model))
        except BaseException:
            await self.close()
            raise
        self._connected = True
        self.program.start_heartbeat()
        if upload:
            try:
                await self.upload_program()
            except BaseException:
                await self.close()
                raise

    @property
    def model(self) -> ArmModel | None:
        """The arm's model: the controller's, once connected (before: the cell file's)."""
        return self.limits.model

    async def close(self) -> None:
        """Stop the heartbeat and close every connection (the program's watchdog then stops
        any motion within ``watchdog_s``)."""
        if self._connected and self.program.session and self.rtde.is_streaming:
            with contextlib.suppress(URError):
                self.stop_now()  # best effort; the watchdog would stop it anyway
        self._connected = False
        await self.program.stop_heartbeat()
        await self.dashboard.close()
        await self.secondary.close()
        await self.rtde.close()

    async def __aenter__(self) -> Arm:
        await self.connect()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    @property
    def cycle_s(self) -> float:
        """The controller cycle: 2 ms on e-Series, 8 ms on CB3."""
        return self.program.cycle_s

    @property
    def session(self) -> int:
        """The session token of the running control program (0 before the first upload)."""
        return self.program.session

    def program_text(self, session: int) -> str:
        """The control program with this connection's settings and session token."""
        return self.program.program_text(session)

    async def restart_program_if_stopped(self) -> bool:
        """Upload the control program again and set the tool, if the program is not running
        (before a retry: a stop over the secondary interface replaced it). True if it did."""
        s = self.rtde.latest
        if s is None or not isinstance(fault_in(s, self.session), ProgramStopped):
            return False
        await self.upload_program()
        await self.set_tcp(self.config.tcp)
        await self.set_payload(self.config.payload_kg, self.config.payload_cog_m)
        return True

    async def upload_program(self) -> None:
        """Upload the control program and wait until it runs with our session token."""
        await self.program.upload(self.program_text)

    # --- safety (``self.safety``) -----------------------------------------------------------

    @property
    def events(self) -> asyncio.Queue[SafetyEvent]:
        """Every safety event, in order (bounded: the newest are dropped when nobody reads)."""
        return self.safety.events

    @property
    def event_listeners(self) -> list[Callable[[SafetyEvent], None]]:
        """Called synchronously with each safety event."""
        return self.safety.event_listeners

    @property
    def protective_stopped(self) -> asyncio.Event:
        """Set while the arm is in a protective stop."""
        return self.safety.protective_stopped

    @property
    def emergency_stopped(self) -> asyncio.Event:
        """Set while the arm is emergency-stopped."""
        return self.safety.emergency_stopped

    # --- state ----------------------------------------------------------------------------

    def state(self) -> ArmState:
        """The newest state; ``LinkLost`` when there is none or it is stale."""
        s = self.rtde.latest
        if s is None or self.rtde.age_s() > STALE_S:
            raise LinkLost("no fresh RTDE state from the controller")
        return ArmState.from_rtde(s)

    def tcp_pose(self) -> np.ndarray:
        return self.state().tcp_pose

    def tcp_speed(self) -> np.ndarray:
        return self.state().tcp_speed

    def speed_fraction(self) -> float:
        """How fast the controller runs motions now, 0..1: the pendant's speed slider (RTDE
        ``speed_scaling``, which also dips while the controller limits a trajectory)."""
        return float(self.state().speed_scaling)

    def joints(self) -> np.ndarray:
        return self.state().joints

    def robot_mode(self) -> str:
        return name_of(RobotMode, self.state().robot_mode)

    def safety_mode(self) -> str:
        return name_of(SafetyMode, self.state().safety_mode)

    def runtime_state(self) -> str:
        return name_of(RuntimeState, self.state().runtime_state)

    # --- motion ---------------------------------------------------------------------------

    async def _motion(self, cmd: mb.Command, timeout_s: float | None) -> ArmState:
        """Send a motion and wait until it finished; stop the arm if the wait ends otherwise."""
        timeout_s = self.config.limits.move_timeout_s if timeout_s is None else timeout_s
        await self.program.ready()
        seq = self.program.send(cmd)
        try:
            return ArmState.from_rtde(await self.program.wait_seq(seq, timeout_s, done=True))
        except (CommandTimeout, asyncio.CancelledError):
            with contextlib.suppress(URError):
                self.program.send(mb.stopl(self.config.stop_accel_m_s2))
            raise

    async def move_l(
        self,
        pose: Vector,
        speed_m_s: float | None = None,
        accel_m_s2: float | None = None,
        timeout_s: float | None = None,
    ) -> ArmState:
        """Linear move of the TCP to ``pose``; returns the state once the program finished it."""
        target, v, a = self.limits.linear(pose, speed_m_s, accel_m_s2)
        return await self._motion(mb.movel(target, a, v), timeout_s)

    async def move_j(
        self,
        joints: Vector,
        speed_rad_s: float | None = None,
        accel_rad_s2: float | None = None,
        timeout_s: float | None = None,
    ) -> ArmState:
        """Joint move to ``joints`` (rad); the target's TCP must lie in the workspace."""
        target, v, a = self.limits.joint(joints, speed_rad_s, accel_rad_s2)
        return await self._motion(mb.movej(target, a, v), timeout_s)

    def _check_speedl(
        self, twist: Vector, accel_m_s2: float | None, time_s: float, *, guarded: bool = False
    ) -> tuple[np.ndarray, float, float]:
        """A speedl's twist, acceleration and duration, its end point in the workspace."""
        xd, a, t = self.limits.speedl(twist, accel_m_s2, time_s, guarded=guarded)
        self.limits.check_workspace(self.tcp_pose()[:3] + xd[:3] * t, "speedl end point")
        return xd, a, t

    async def speed_l(
        self, twist: Vector, accel_m_s2: float | None = None, time_s: float = 1.0
    ) -> int:
        """Move at a TCP twist for at most ``time_s`` (the program stops it then).

        Returns once the program accepted it, with its sequence number (``wait_done``).
        """
        xd, a, t = self._check_speedl(twist, accel_m_s2, time_s)
        await self.program.ready()
        seq = self.program.send(mb.speedl(xd, a, t))
        await self.program.wait_seq(seq, ACK_TIMEOUT_S, done=False)
        return seq

    async def wait_done(self, seq: int, timeout_s: float) -> ArmState:
        """Wait until command ``seq`` finished."""
        return ArmState.from_rtde(await self.program.wait_seq(seq, timeout_s, done=True))

    def stop_now(
        self,
        decel_m_s2: float | None = None,
        joint_space: bool = False,
        decel_rad_s2: float | None = None,
    ) -> int:
        """Write a stop command immediately (synchronous: it is on the socket on return).

        ``stopl(decel_m_s2)`` by default, ``stopj(decel_rad_s2)`` with ``joint_space`` (each
        deceleration defaults to the configured one). When RTDE is lost or quiet the stop also
        goes over the secondary interface (``drivers.ur.stopping``).
        """
        if joint_space:
            if decel_m_s2 is not None:
                raise IllegalRequest("a joint-space stop takes decel_rad_s2, not decel_m_s2")
            d = self.config.watchdog_decel_rad_s2 if decel_rad_s2 is None else decel_rad_s2
            return send_stop(self.program, self.secondary, mb.stopj(d), stop_program(d, True))
        if decel_rad_s2 is not None:
            raise IllegalRequest("a linear stop takes decel_m_s2; decel_rad_s2 is for joint_space")
        d = self.config.stop_accel_m_s2 if decel_m_s2 is None else decel_m_s2
        return send_stop(self.program, self.secondary, mb.stopl(d), stop_program(d))

    async def stop(
        self,
        decel_m_s2: float | None = None,
        joint_space: bool = False,
        decel_rad_s2: float | None = None,
    ) -> ArmState:
        """Stop any motion and wait until the program finished decelerating."""
        return await self._wait_stopped(self.stop_now(decel_m_s2, joint_space, decel_rad_s2))

    async def _wait_stopped(self, seq: int) -> ArmState:
        return ArmState.from_rtde(await self.program.wait_seq(seq, STOP_TIMEOUT_S, done=True))

    async def move_until(
        self,
        direction: Vector,
        speed_m_s: float,
        samples: AsyncIterable[T],
        condition: Callable[[T], bool],
        *,
        max_distance_m: float = 0.1,
        accel_m_s2: float | None = None,
        decel_m_s2: float | None = None,
    ) -> GuardResult:
        """Guarded move: speedl along ``direction`` until ``condition(sample)`` holds.

        The stop is written to the socket in the same event-loop step as the tripping sample
        is examined. Raises ``sdi_hw.errors.GuardNotTripped`` when the move covered
        ``max_distance_m`` or the samples ended first (the arm is stopped either way).
        """
        twist, t = self.limits.guard(direction, speed_m_s, max_distance_m)
        xd, a, t = self._check_speedl(twist, accel_m_s2, t, guarded=True)
        start = self.tcp_pose()[:3]
        # The pendant's slider scales the speedl's speed, not its time: at 50 % the distance
        # needs twice the time. The distance stays the bound: a slider raised mid-move is
        # stopped there by the guard below, not by the speedl's end.
        t *= 1.0 / min(1.0, max(self.speed_fraction(), MIN_SPEED_FRACTION))
        await self.program.ready()
        seq = self.program.send(mb.speedl(xd, a, t))

        async def guard() -> tuple[T, float, np.ndarray]:
            async for sample in samples:
                latest = self.rtde.latest
                pose = np.array(latest["actual_TCP_pose"]) if latest else np.full(6, np.nan)
                if condition(sample):
                    self.stop_now(decel_m_s2)
                    return sample, time.monotonic(), pose
                if float(np.linalg.norm(pose[:3] - start)) >= max_distance_m:
                    self.stop_now(decel_m_s2)
                    break
            else:
                raise GuardNotTripped("the sample stream ended before the condition held")
            raise GuardNotTripped(f"moved {max_distance_m} m without the condition holding")

        guard_task = asyncio.create_task(guard(), name="ur-guard")
        watch_task = asyncio.create_task(
            self.program.wait_seq(seq, t + self.config.limits.move_timeout_s, done=True),
            name="ur-guard-watch",
        )
        try:
            await asyncio.wait({guard_task, watch_task}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for task in (guard_task, watch_task):
                if not task.done():
                    task.cancel()
            await asyncio.gather(guard_task, watch_task, return_exceptions=True)
        if guard_task.done() and not guard_task.cancelled() and guard_task.exception() is None:
            sample, tripped_at, pose = guard_task.result()
            final = await self._wait_stopped(self.program.last_seq)
            return GuardResult(sample, tripped_at, pose, final.tcp_pose)
        # The motion ended, faulted, or the samples ran out: make sure the arm is stopped.
        with contextlib.suppress(URError):
            await self.stop(decel_m_s2)
        guard_exc = None if guard_task.cancelled() else guard_task.exception()
        if guard_exc is not None:
            raise guard_exc
        exc = watch_task.exception() if not watch_task.cancelled() else None
        if exc is not None and not isinstance(exc, CommandPreempted):
            raise exc
        raise GuardNotTripped(f"moved {max_distance_m} m without the condition holding")

    async def servo_path(
        self,
        poses: Sequence[Vector],
        *,
        lookahead_s: float | None = None,
        gain: float | None = None,
        decel_m_s2: float | None = None,
    ) -> ArmState:
        """Stream ``poses`` one per controller cycle (paced by the RTDE state), then stop."""
        path = self.limits.servo_poses(poses)
        dt = 1.0 / self.rtde.frequency_hz
        self.limits.servo_steps(path, self.tcp_pose(), dt)
        it = iter(path)
        limit = len(path) * dt * 20 + self.config.limits.move_timeout_s
        return await servo.stream(
            self,
            lambda: next(it, None),
            limit,
            f"of {len(path)} poses",
            lookahead_s,
            gain,
            decel_m_s2,
        )

    async def servo_follow(
        self,
        next_pose: Callable[[], Vector | None],
        limit_s: float,
        *,
        lookahead_s: float | None = None,
        gain: float | None = None,
        decel_m_s2: float | None = None,
    ) -> ArmState:
        """Stream the poses ``next_pose()`` gives, one per controller cycle, until it gives
        None or ``limit_s`` ends (``CommandTimeout``), then stop: a path decided as it goes
        (a regrasp slaved to the opening the gripper reports). Each pose is checked as it
        comes, as ``servo_path`` checks a whole path: finite, in the workspace, within the TCP
        speed limit of the one before (``IllegalRequest``, the arm stopped)."""
        dt = 1.0 / self.rtde.frequency_hz
        checked = servo.checked(self.limits, next_pose, np.asarray(self.tcp_pose(), float), dt)
        return await servo.stream(self, checked, limit_s, "followed", lookahead_s, gain, decel_m_s2)

    # --- settings -------------------------------------------------------------------------

    async def set_tcp(self, pose: Vector) -> None:
        await self.program.command(mb.set_tcp(finite(pose, 6, "TCP")), QUICK_TIMEOUT_S)

    async def set_payload(self, mass_kg: float, cog_m: Vector) -> None:
        cog = self.limits.payload(mass_kg, cog_m)
        await self.program.command(mb.set_payload(mass_kg, cog), QUICK_TIMEOUT_S)

    async def idle(self) -> None:
        """A no-op round trip through the mailbox (proves the program is responsive)."""
        await self.program.command(mb.idle(), QUICK_TIMEOUT_S)

    # --- force mode -----------------------------------------------------------------------

    async def force_mode(
        self,
        wrench: Vector,
        selection: Sequence[bool | int],
        *,
        time_s: float,
        frame: str | Vector = "base",
        limits: Vector = DEFAULT_FORCE_LIMITS,
        damping: float = DEFAULT_DAMPING,
        gain_scaling: float = DEFAULT_GAIN_SCALING,
    ) -> None:
        """Comply along the ``selection`` axes of ``frame`` ("base", "tool": the TCP's at
        the start, or a pose in the base frame) so as to apply ``wrench`` (N, N·m), at most
        at ``limits`` (m/s, rad/s); the program ends it after ``time_s``, at
        ``end_force_mode()`` or at a stop (``force.py``)."""
        req = force_request(
            wrench,
            selection,
            frame=frame,
            limits=limits,
            damping=damping,
            gain_scaling=gain_scaling,
            time_s=time_s,
        )
        for command in req.commands:
            await self.program.command(command, QUICK_TIMEOUT_S)

    async def end_force_mode(self) -> None:
        await self.program.command(mb.end_force_mode(), QUICK_TIMEOUT_S)

    def force_mode_active(self) -> bool:
        """The program reports force mode on (newest state)."""
        return bool(self.rtde.latest is not None and self.rtde.latest.integer(mb.FORCE))

    # --- recovery -------------------------------------------------------------------------

    async def recover(self, timeout_s: float = RECOVERY_TIMEOUT_S) -> None:
        """After a protective stop: wait out the unlock delay, unlock, re-upload the program.

        E-stops are not recovered here (a person must release the button and re-power).
        """
        await recover_protective_stop(
            self.rtde,
            self.dashboard,
            last_stop_at=self.safety.last_stop_at,
            unlock_delay_s=self.config.unlock_delay_s,
            upload=self.upload_program,
            timeout_s=timeout_s,
        )
