"""The UR arm API: state, motion commands through the control program, guarded moves, recovery.

``Arm.connect()`` opens RTDE (state + mailbox inputs), the secondary interface (the control
program is uploaded there and its errors come back there) and the dashboard; it uploads
``control.script`` with a fresh session token and waits until the program reports that token.
A heartbeat task feeds the program's watchdog. Every command is checked against
``URConfig.limits`` before anything is sent (``IllegalRequest``).
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import logging
import math
import random
import time
from collections.abc import AsyncIterable, Callable, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from sdi_hw.config.ur import URConfig
from sdi_hw.drivers.ur import mailbox as mb
from sdi_hw.drivers.ur import script
from sdi_hw.drivers.ur.dashboard import DashboardClient
from sdi_hw.drivers.ur.errors import (
    CommandTimeout,
    ControllerFault,
    ControllerRefused,
    EmergencyStop,
    IllegalRequest,
    LinkLost,
    ProgramStopped,
    ProtectiveStop,
    URError,
    WatchdogTripped,
)
from sdi_hw.drivers.ur.kinematics import tcp_pose as fk_tcp_pose
from sdi_hw.drivers.ur.primary import (
    ErrorCodeMessage,
    PrimaryClient,
    RobotMessage,
    RuntimeExceptionMessage,
)
from sdi_hw.drivers.ur.rtde.client import RTDEClient, RTDEState

log = logging.getLogger(__name__)

STATE_OUTPUTS: tuple[str, ...] = (
    "timestamp",
    "actual_q",
    "actual_qd",
    "actual_TCP_pose",
    "actual_TCP_speed",
    "actual_TCP_force",
    "robot_mode",
    "safety_mode",
    "safety_status_bits",
    "robot_status_bits",
    "runtime_state",
    "speed_scaling",
    *mb.MAILBOX_OUTPUTS,
)

#: Waiting for the freshly uploaded program to report its session token (ur_rtde: 5 s).
PROGRAM_START_TIMEOUT_S = 5.0
#: A command must be accepted (sequence number echoed) within this long: the program reads the
#: mailbox every cycle, so anything beyond a few cycles means it is not running.
ACK_TIMEOUT_S = 1.0
#: stop(): waiting for the arm to be at rest after the stop command (decelerating from 3 m/s at
#: 3 m/s² takes 1 s; a guarded move stops from far less).
STOP_TIMEOUT_S = 3.0
#: Longest time a short, non-motion command (set_tcp, payload, idle) may take.
QUICK_TIMEOUT_S = 1.0
#: After the program stopped, how long to wait for the secondary interface's reason (the
#: controller sends it in the same cycle; 0.2 s covers a busy PC's scheduling).
SCRIPT_ERROR_GRACE_S = 0.2
#: Recovery: the longest wait for the safety system to report NORMAL after unlock.
RECOVERY_TIMEOUT_S = 15.0
#: A state older than this is stale (reading it is refused). Well above a loaded machine's
#: scheduling hiccups; a dead link is caught sooner by the RTDE client's silence timeout.
STALE_S = 0.5
#: Joint position limit of every UR10 joint (±2π).
JOINT_LIMIT_RAD = 2 * math.pi

#: ERROR_CODE of a script refused in Local mode (spec §3.1).
C210_SCRIPT_REFUSED = 210
SAFETY_NORMAL = 1
SAFETY_REDUCED = 2
SAFETY_PROTECTIVE_STOP = 3
SAFETY_ESTOP = (6, 7)
RUNTIME_PLAYING = 2
ROBOT_MODE_NAMES = {
    -1: "NO_CONTROLLER",
    0: "DISCONNECTED",
    1: "CONFIRM_SAFETY",
    2: "BOOTING",
    3: "POWER_OFF",
    4: "POWER_ON",
    5: "IDLE",
    6: "BACKDRIVE",
    7: "RUNNING",
    8: "UPDATING_FIRMWARE",
}
SAFETY_MODE_NAMES = {
    1: "NORMAL",
    2: "REDUCED",
    3: "PROTECTIVE_STOP",
    4: "RECOVERY",
    5: "SAFEGUARD_STOP",
    6: "SYSTEM_EMERGENCY_STOP",
    7: "ROBOT_EMERGENCY_STOP",
    8: "VIOLATION",
    9: "FAULT",
    10: "VALIDATE_JOINT_ID",
    11: "UNDEFINED_SAFETY_MODE",
    12: "AUTOMATIC_MODE_SAFEGUARD_STOP",
    13: "SYSTEM_THREE_POSITION_ENABLING_STOP",
}
RUNTIME_STATE_NAMES = {
    0: "STOPPING",
    1: "STOPPED",
    2: "PLAYING",
    3: "PAUSING",
    4: "PAUSED",
    5: "RESUMING",
}

T = TypeVar("T")


class CommandPreempted(URError):
    """A later command replaced this one before it finished (e.g. ``stop()`` during a move)."""


class ScriptRefused(ControllerRefused):
    """The controller would not run our script (C210: not in Remote Control mode)."""


class GuardNotTripped(URError):
    """A guarded move ran its whole distance (or its samples ended) without the condition."""


class SafetyEventKind(enum.Enum):
    PROTECTIVE_STOP = "protective_stop"
    EMERGENCY_STOP = "emergency_stop"
    NORMAL = "normal"
    PROGRAM_STOPPED = "program_stopped"
    SCRIPT_ERROR = "script_error"


@dataclass(frozen=True, slots=True)
class SafetyEvent:
    kind: SafetyEventKind
    t: float
    safety_mode: int
    detail: str = ""


@dataclass(frozen=True, slots=True)
class ArmState:
    """A decoded RTDE state."""

    timestamp: float
    received_at: float
    tcp_pose: np.ndarray
    tcp_speed: np.ndarray
    tcp_force: np.ndarray
    joints: np.ndarray
    joint_speeds: np.ndarray
    robot_mode: int
    safety_mode: int
    runtime_state: int
    speed_scaling: float

    @classmethod
    def from_rtde(cls, s: RTDEState) -> ArmState:
        v = s.values
        return cls(
            timestamp=float(v["timestamp"]),  # type: ignore[arg-type]
            received_at=s.received_at,
            tcp_pose=np.array(v["actual_TCP_pose"]),
            tcp_speed=np.array(v["actual_TCP_speed"]),
            tcp_force=np.array(v["actual_TCP_force"]),
            joints=np.array(v["actual_q"]),
            joint_speeds=np.array(v["actual_qd"]),
            robot_mode=int(v["robot_mode"]),  # type: ignore[arg-type]
            safety_mode=int(v["safety_mode"]),  # type: ignore[arg-type]
            runtime_state=int(v["runtime_state"]),  # type: ignore[arg-type]
            speed_scaling=float(v["speed_scaling"]),  # type: ignore[arg-type]
        )


@dataclass(frozen=True, slots=True)
class GuardResult:
    """What ended a guarded move: the tripping sample, when it arrived, the pose then."""

    sample: Any
    tripped_at: float
    pose_at_trip: np.ndarray
    final_pose: np.ndarray


def _seq_after(a: int, b: int) -> bool:
    """Sequence number ``a`` was issued after ``b`` (both from one ``Sequencer``; wraps)."""
    return a != b and (a - b) % (mb.INT32_MAX - 1) < (mb.INT32_MAX // 2)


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
        self.session = 0
        self.events: asyncio.Queue[SafetyEvent] = asyncio.Queue(maxsize=256)
        self.event_listeners: list[Callable[[SafetyEvent], None]] = []
        self.protective_stopped = asyncio.Event()
        self.emergency_stopped = asyncio.Event()
        self.last_stop_at: float | None = None
        self.script_errors: list[URError] = []
        self._script_error_seen = asyncio.Event()
        self._seq = mb.Sequencer()
        self._heartbeat = 0
        self._hb_task: asyncio.Task[None] | None = None
        self._last_safety: int | None = None
        self._last_runtime: int | None = None
        self._connected = False

    # --- lifecycle ------------------------------------------------------------------------

    async def connect(self, upload: bool = True) -> None:
        """Open every interface, start the heartbeat and (by default) upload the program."""
        try:
            await self.rtde.connect()
            self.rtde.listeners.append(self._on_state)
            await self.secondary.connect()
            self.secondary.listeners.append(self._on_robot_message)
            await self.dashboard.connect()
        except BaseException:
            await self.close()
            raise
        self._connected = True
        self._hb_task = asyncio.create_task(self._heartbeat_loop(), name="ur-heartbeat")
        if upload:
            try:
                await self.upload_program()
            except BaseException:
                await self.close()
                raise

    async def close(self) -> None:
        """Stop the heartbeat and close every connection (the program's watchdog then stops
        any motion within ``watchdog_s``)."""
        if self._connected and self.session and self.rtde.is_streaming:
            with contextlib.suppress(URError):
                self.stop_now()  # best effort; the watchdog would stop it anyway
        self._connected = False
        if self._hb_task is not None:
            self._hb_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._hb_task
            self._hb_task = None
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
        v = self.rtde.controller_version
        return 1.0 / (v.max_frequency_hz if v is not None else 500.0)

    def program_text(self, session: int) -> str:
        """The control program with this connection's settings and session token."""
        c = self.config
        return script.render_control_program(
            {
                "session_token": session,
                "watchdog_cycles": max(1, round(c.watchdog_s / self.cycle_s)),
                "watchdog_decel": c.watchdog_decel_rad_s2,
                "stop_decel": c.stop_accel_m_s2,
            }
        )

    async def upload_program(self) -> None:
        """Upload the control program and wait until it runs with our session token."""
        session = random.randint(1, mb.INT32_MAX - 1)
        base = random.randint(1, 1 << 30)
        # The program starts by taking the current sequence number as "already seen".
        self._seq = mb.Sequencer(base)
        self.rtde.write_inputs("command", mb.idle().values(base))
        errors_before = len(self.script_errors)
        if self.secondary.closed.is_set():  # the secondary link dropped since connect
            await self.secondary.connect()
        self.secondary.send_script(self.program_text(session))

        def started(s: RTDEState) -> bool:
            if len(self.script_errors) > errors_before:
                raise self.script_errors[-1]
            return s[mb.SESSION] == session and s["runtime_state"] == RUNTIME_PLAYING

        try:
            await self.rtde.wait_for(started, PROGRAM_START_TIMEOUT_S)
        except TimeoutError:
            raise ProgramStopped(
                f"control program did not start within {PROGRAM_START_TIMEOUT_S} s"
            ) from None
        self.session = session
        log.info("control program running, session %d", session)

    # --- events ---------------------------------------------------------------------------

    def _emit(self, kind: SafetyEventKind, mode: int, detail: str = "") -> None:
        ev = SafetyEvent(kind, time.monotonic(), mode, detail)
        with contextlib.suppress(asyncio.QueueFull):
            self.events.put_nowait(ev)
        for listener in self.event_listeners:
            listener(ev)

    def _on_state(self, s: RTDEState) -> None:
        mode = int(s["safety_mode"])  # type: ignore[arg-type]
        runtime = int(s["runtime_state"])  # type: ignore[arg-type]
        if mode != self._last_safety:
            if mode == SAFETY_PROTECTIVE_STOP:
                self.last_stop_at = time.monotonic()
                self.protective_stopped.set()
                self._emit(SafetyEventKind.PROTECTIVE_STOP, mode)
            elif mode in SAFETY_ESTOP:
                self.last_stop_at = time.monotonic()
                self.emergency_stopped.set()
                self._emit(SafetyEventKind.EMERGENCY_STOP, mode)
            elif mode in (SAFETY_NORMAL, SAFETY_REDUCED) and self._last_safety is not None:
                self.protective_stopped.clear()
                self.emergency_stopped.clear()
                self._emit(SafetyEventKind.NORMAL, mode)
            self._last_safety = mode
        if runtime != self._last_runtime:
            if self._last_runtime == RUNTIME_PLAYING and runtime == 1:
                self._emit(SafetyEventKind.PROGRAM_STOPPED, mode)
            self._last_runtime = runtime

    def _on_robot_message(self, msg: RobotMessage) -> None:
        if isinstance(msg.payload, RuntimeExceptionMessage):
            err: URError = msg.payload.error()
        elif isinstance(msg.payload, ErrorCodeMessage) and msg.payload.code == C210_SCRIPT_REFUSED:
            err = ScriptRefused(
                f"controller refused the script (C{msg.payload.code}: {msg.payload.text}); "
                "is the robot in Remote Control mode?"
            )
        else:
            return
        self.script_errors.append(err)
        self._script_error_seen.set()
        self._emit(SafetyEventKind.SCRIPT_ERROR, self._last_safety or 0, str(err))

    # --- heartbeat ------------------------------------------------------------------------

    @property
    def heartbeat_period_s(self) -> float:
        """Five beats per watchdog period: a single late beat never trips it."""
        return self.config.watchdog_s / 5

    async def _heartbeat_loop(self) -> None:
        period = self.heartbeat_period_s
        while True:
            self._beat()
            await asyncio.sleep(period)

    def _beat(self) -> None:
        self._heartbeat = (self._heartbeat + 1) % mb.INT32_MAX
        with contextlib.suppress(LinkLost):
            self.rtde.write_inputs("heartbeat", [self._heartbeat])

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

    def joints(self) -> np.ndarray:
        return self.state().joints

    def robot_mode(self) -> str:
        return ROBOT_MODE_NAMES.get(self.state().robot_mode, "UNKNOWN")

    def safety_mode(self) -> str:
        return SAFETY_MODE_NAMES.get(self.state().safety_mode, "UNKNOWN")

    def runtime_state(self) -> str:
        return RUNTIME_STATE_NAMES.get(self.state().runtime_state, "UNKNOWN")

    # --- limit checks (before anything is sent) ---------------------------------------------

    def _finite(self, values: Sequence[float], n: int, what: str) -> np.ndarray:
        try:
            arr = np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            raise IllegalRequest(f"{what} must be {n} numbers") from None
        if arr.shape != (n,):
            raise IllegalRequest(f"{what} must be {n} numbers, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise IllegalRequest(f"{what} has a non-finite value: {arr.tolist()}")
        return arr

    def _check_positive(self, value: float, limit: float, what: str, key: str) -> float:
        if not (math.isfinite(value) and value > 0):
            raise IllegalRequest(f"{what} must be positive, got {value}")
        if value > limit:
            raise IllegalRequest(f"{what} {value} exceeds limits.{key} = {limit}")
        return float(value)

    def check_workspace(self, position: Sequence[float], what: str = "target") -> None:
        ws = self.config.limits.workspace
        for axis, value, (lo, hi) in zip("xyz", position, (ws.x, ws.y, ws.z), strict=True):
            if not lo <= value <= hi:
                raise IllegalRequest(
                    f"{what} {axis} = {value:.4f} m is outside limits.workspace.{axis} "
                    f"= [{lo}, {hi}]"
                )

    def _tcp_limits(self, v: float | None, a: float | None) -> tuple[float, float]:
        lim = self.config.limits
        v = lim.max_tcp_speed_m_s if v is None else v
        a = lim.max_tcp_accel_m_s2 if a is None else a
        return (
            self._check_positive(v, lim.max_tcp_speed_m_s, "TCP speed", "max_tcp_speed_m_s"),
            self._check_positive(a, lim.max_tcp_accel_m_s2, "TCP accel", "max_tcp_accel_m_s2"),
        )

    # --- mailbox --------------------------------------------------------------------------

    def _send(self, cmd: mb.Command) -> int:
        """Write a command now (no await between the caller's decision and the wire)."""
        seq = self._seq.next()
        self.rtde.write_inputs("command", cmd.values(seq))
        return seq

    def _fault_in(self, s: RTDEState) -> URError | None:
        mode = int(s["safety_mode"])  # type: ignore[arg-type]
        if mode == SAFETY_PROTECTIVE_STOP:
            return ProtectiveStop("the arm is in a protective stop")
        if mode in SAFETY_ESTOP:
            return EmergencyStop(f"the arm is emergency-stopped ({SAFETY_MODE_NAMES[mode]})")
        if mode not in (SAFETY_NORMAL, SAFETY_REDUCED):
            name = SAFETY_MODE_NAMES.get(mode, str(mode))
            return ControllerFault(f"safety mode {name}")
        if s["runtime_state"] != RUNTIME_PLAYING or s[mb.SESSION] != self.session:
            name = RUNTIME_STATE_NAMES.get(int(s["runtime_state"]), "?")  # type: ignore[arg-type]
            return ProgramStopped(f"the control program is not running (runtime {name})")
        return None

    async def _wait_seq(self, seq: int, timeout_s: float, *, done: bool) -> RTDEState:
        """Wait until the program accepted (``done=False``) or finished ``seq``."""
        errors_before = len(self.script_errors)

        def check(s: RTDEState) -> bool:
            if len(self.script_errors) > errors_before:
                raise self.script_errors[-1]
            ack, fin = int(s[mb.ACK]), int(s[mb.DONE])  # type: ignore[arg-type]
            if fin == seq:
                result = int(s[mb.RESULT])  # type: ignore[arg-type]
                if result == mb.Result.WATCHDOG:
                    raise WatchdogTripped("the heartbeat watchdog stopped this motion")
                if result == mb.Result.REFUSED_TRIPPED:
                    raise WatchdogTripped("command refused: the watchdog is tripped")
                if result == mb.Result.UNKNOWN_CODE:
                    raise ControllerRefused("the control program does not know this command")
                return True
            if not done and ack == seq:
                return True
            if _seq_after(ack, seq):
                raise CommandPreempted(f"command {seq} was replaced by command {ack}")
            fault = self._fault_in(s)
            if fault is not None:
                raise fault
            return False

        try:
            return await self.rtde.wait_for(check, timeout_s)
        except TimeoutError:
            what = "finished" if done else "accepted"
            raise CommandTimeout(f"command {seq} not {what} within {timeout_s} s") from None
        except ProgramStopped as stopped:
            # The reason (a runtime exception) comes on the secondary interface, which may
            # trail RTDE by a moment: give it that moment, then report the better error.
            if len(self.script_errors) == errors_before:
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(SCRIPT_ERROR_GRACE_S):
                        while len(self.script_errors) == errors_before:
                            self._script_error_seen.clear()
                            await self._script_error_seen.wait()
            if len(self.script_errors) > errors_before:
                raise self.script_errors[-1] from stopped
            raise

    async def _command(self, cmd: mb.Command, timeout_s: float) -> RTDEState:
        await self._ready()
        seq = self._send(cmd)
        return await self._wait_seq(seq, timeout_s, done=True)

    async def _ready(self) -> None:
        """Refuse a command when the link is down or the arm/program is not able to run it.

        Just after a reconnect the first state may still be on its way: wait for it briefly.
        """
        if not self.rtde.is_streaming:
            raise LinkLost("RTDE is not streaming (reconnecting?)")
        s = self.rtde.latest
        if s is None:
            try:
                s = await self.rtde.wait_for(lambda _: True, ACK_TIMEOUT_S)
            except TimeoutError:
                raise LinkLost(f"no RTDE state within {ACK_TIMEOUT_S} s") from None
        fault = self._fault_in(s)
        if fault is not None:
            raise fault

    async def _motion(self, cmd: mb.Command, timeout_s: float | None) -> ArmState:
        timeout_s = self.config.limits.move_timeout_s if timeout_s is None else timeout_s
        await self._ready()
        seq = self._send(cmd)
        try:
            return ArmState.from_rtde(await self._wait_seq(seq, timeout_s, done=True))
        except CommandTimeout:
            with contextlib.suppress(URError):
                self._send(mb.stopl(self.config.stop_accel_m_s2))
            raise
        except asyncio.CancelledError:
            with contextlib.suppress(URError):
                self._send(mb.stopl(self.config.stop_accel_m_s2))
            raise

    # --- motion ---------------------------------------------------------------------------

    async def move_l(
        self,
        pose: Sequence[float],
        v: float | None = None,
        a: float | None = None,
        timeout_s: float | None = None,
    ) -> ArmState:
        """Linear move of the TCP to ``pose``; returns the state once the program finished it."""
        target = self._finite(pose, 6, "pose")
        v, a = self._tcp_limits(v, a)
        self.check_workspace(target[:3])
        return await self._motion(mb.movel(target, a, v), timeout_s)

    async def move_j(
        self,
        q: Sequence[float],
        v: float | None = None,
        a: float | None = None,
        timeout_s: float | None = None,
    ) -> ArmState:
        """Joint move to ``q`` (rad); the target's TCP must lie in the workspace."""
        lim = self.config.limits
        target = self._finite(q, 6, "joints")
        if np.any(np.abs(target) > JOINT_LIMIT_RAD):
            raise IllegalRequest(f"joint target beyond ±2π: {target.tolist()}")
        v = lim.max_joint_speed_rad_s if v is None else v
        a = lim.max_joint_accel_rad_s2 if a is None else a
        v = self._check_positive(
            v, lim.max_joint_speed_rad_s, "joint speed", "max_joint_speed_rad_s"
        )
        a = self._check_positive(
            a, lim.max_joint_accel_rad_s2, "joint accel", "max_joint_accel_rad_s2"
        )
        self.check_workspace(fk_tcp_pose(target, self.config.tcp)[:3], "joint target's TCP")
        return await self._motion(mb.movej(target, a, v), timeout_s)

    def _check_speedl(
        self, twist: Sequence[float], a: float | None, t: float, *, guarded: bool = False
    ) -> tuple[np.ndarray, float, float]:
        """Speed, acceleration, duration and end point of a speedl; a guarded move is bounded
        by its distance (checked as the end point) rather than by ``max_speedl_time_s``."""
        lim = self.config.limits
        xd = self._finite(twist, 6, "twist")
        speed = float(np.linalg.norm(xd[:3]))
        if speed > lim.max_tcp_speed_m_s:
            raise IllegalRequest(
                f"TCP speed {speed:.4f} exceeds limits.max_tcp_speed_m_s = {lim.max_tcp_speed_m_s}"
            )
        _, a = self._tcp_limits(None, a)
        if guarded:
            if not (math.isfinite(t) and t > 0):
                raise IllegalRequest(f"guarded-move duration must be positive, got {t}")
        else:
            t = self._check_positive(t, lim.max_speedl_time_s, "speedl time", "max_speedl_time_s")
        end = self.tcp_pose()[:3] + xd[:3] * t
        self.check_workspace(end, "speedl end point")
        return xd, a, t

    async def speed_l(self, twist: Sequence[float], a: float | None = None, t: float = 1.0) -> int:
        """Move at a TCP twist for at most ``t`` s (the program stops it then).

        Returns once the program accepted it, with its sequence number (``wait_done``).
        """
        xd, a, t = self._check_speedl(twist, a, t)
        await self._ready()
        seq = self._send(mb.speedl(xd, a, t))
        await self._wait_seq(seq, ACK_TIMEOUT_S, done=False)
        return seq

    async def wait_done(self, seq: int, timeout_s: float) -> ArmState:
        """Wait until command ``seq`` finished."""
        return ArmState.from_rtde(await self._wait_seq(seq, timeout_s, done=True))

    def stop_now(self, decel: float | None = None, joint_space: bool = False) -> int:
        """Write a stop command immediately (synchronous: it is on the socket on return).

        ``stopl(decel)`` (m/s²) by default, ``stopj(decel)`` (rad/s²) with ``joint_space``.
        """
        if joint_space:
            d = self.config.watchdog_decel_rad_s2 if decel is None else decel
            return self._send(mb.stopj(d))
        d = self.config.stop_accel_m_s2 if decel is None else decel
        return self._send(mb.stopl(d))

    async def stop(self, decel: float | None = None, joint_space: bool = False) -> ArmState:
        """Stop any motion and wait until the program finished decelerating."""
        seq = self.stop_now(decel, joint_space)
        return ArmState.from_rtde(await self._wait_seq(seq, STOP_TIMEOUT_S, done=True))

    async def move_until(
        self,
        direction: Sequence[float],
        speed: float,
        samples: AsyncIterable[T],
        condition: Callable[[T], bool],
        *,
        max_distance_m: float = 0.1,
        a: float | None = None,
        decel_m_s2: float | None = None,
    ) -> GuardResult:
        """Guarded move: speedl along ``direction`` until ``condition(sample)`` holds.

        The stop is written to the socket in the same event-loop step as the tripping sample
        is examined. Raises ``GuardNotTripped`` when the move covered ``max_distance_m`` or the
        samples ended first (the arm is stopped either way).
        """
        d = self._finite(direction, 3, "direction")
        norm = float(np.linalg.norm(d))
        if norm == 0:
            raise IllegalRequest("guarded-move direction is the zero vector")
        speed = self._check_positive(
            speed, self.config.limits.max_tcp_speed_m_s, "guard speed", "max_tcp_speed_m_s"
        )
        if not (math.isfinite(max_distance_m) and max_distance_m > 0):
            raise IllegalRequest(f"max_distance_m must be positive, got {max_distance_m}")
        twist = np.concatenate([d / norm * speed, np.zeros(3)])
        t = max_distance_m / speed
        xd, a, t = self._check_speedl(twist, a, t, guarded=True)
        await self._ready()
        seq = self._send(mb.speedl(xd, a, t))

        async def guard() -> tuple[T, float, np.ndarray]:
            async for sample in samples:
                if condition(sample):
                    self.stop_now(decel_m_s2)
                    tripped_at = time.monotonic()
                    latest = self.rtde.latest
                    pose = np.array(latest["actual_TCP_pose"]) if latest else np.full(6, np.nan)
                    return sample, tripped_at, pose
            raise GuardNotTripped("the sample stream ended before the condition held")

        guard_task = asyncio.create_task(guard(), name="ur-guard")
        watch_task = asyncio.create_task(
            self._wait_seq(seq, t + self.config.limits.move_timeout_s, done=True),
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
            final = await self._wait_stopped(self._seq.last)
            return GuardResult(sample, tripped_at, pose, final.tcp_pose)
        # The motion ended, faulted, or the samples ran out: make sure the arm is stopped.
        with contextlib.suppress(URError):
            await self.stop(decel_m_s2)
        if not guard_task.cancelled() and guard_task.exception() is not None:
            raise guard_task.exception()  # type: ignore[misc]
        exc = watch_task.exception() if not watch_task.cancelled() else None
        if exc is not None and not isinstance(exc, CommandPreempted):
            raise exc
        raise GuardNotTripped(f"moved {max_distance_m} m without the condition holding")

    async def _wait_stopped(self, seq: int) -> ArmState:
        return ArmState.from_rtde(await self._wait_seq(seq, STOP_TIMEOUT_S, done=True))

    async def servo_path(
        self,
        poses: Sequence[Sequence[float]],
        *,
        lookahead_s: float | None = None,
        gain: float | None = None,
        decel_m_s2: float | None = None,
    ) -> ArmState:
        """Stream ``poses`` one per controller cycle (paced by the RTDE state), then stop."""
        path = np.array([self._finite(p, 6, f"path pose {i}") for i, p in enumerate(poses)])
        if len(path) == 0:
            raise IllegalRequest("empty servo path")
        dt = 1.0 / self.rtde.frequency_hz
        vmax = self.config.limits.max_tcp_speed_m_s
        start = self.tcp_pose()
        steps = np.linalg.norm(np.diff(np.vstack([start[None, :], path])[:, :3], axis=0), axis=1)
        for i, (p, step) in enumerate(zip(path, steps, strict=True)):
            self.check_workspace(p[:3], f"path pose {i}")
            if step / dt > vmax * (1 + 1e-9):
                raise IllegalRequest(
                    f"path pose {i} is {step * 1000:.2f} mm from the previous one: "
                    f"{step / dt:.3f} m/s exceeds limits.max_tcp_speed_m_s = {vmax}"
                )
        look = self.config.servo_lookahead_s if lookahead_s is None else lookahead_s
        g = self.config.servo_gain if gain is None else gain
        await self._ready()
        seq = 0
        i = 0
        limit = len(path) * dt * 20 + self.config.limits.move_timeout_s
        t0 = time.monotonic()
        try:
            async with asyncio.timeout(limit):
                # depth 1: after a hiccup, answer only the newest state (the path slows down
                # rather than skipping points, which would exceed the speed limit)
                async for s in self.rtde.states(depth=1):
                    fault = self._fault_in(s)
                    if fault is not None:
                        raise fault
                    if i >= len(path):
                        break
                    seq = self._send(mb.servo(path[i], dt, look, g))
                    i += 1
        except TimeoutError as exc:
            if isinstance(exc, URError):
                raise
            raise CommandTimeout(
                f"servo path: {i} of {len(path)} poses sent in {time.monotonic() - t0:.2f} s "
                f"(limit {limit:.2f} s: 20 periods a pose + limits.move_timeout_s)"
            ) from None
        await self._wait_seq(seq, ACK_TIMEOUT_S, done=True)
        return await self.stop(decel_m_s2)

    # --- settings -------------------------------------------------------------------------

    async def set_tcp(self, pose: Sequence[float]) -> None:
        await self._command(mb.set_tcp(self._finite(pose, 6, "TCP")), QUICK_TIMEOUT_S)

    async def set_payload(self, mass_kg: float, cog_m: Sequence[float]) -> None:
        if not (math.isfinite(mass_kg) and 0 <= mass_kg <= 12.5):
            raise IllegalRequest(f"payload {mass_kg} kg outside [0, 12.5] (UR10)")
        cog = self._finite(cog_m, 3, "centre of gravity")
        await self._command(mb.set_payload(mass_kg, cog), QUICK_TIMEOUT_S)

    async def idle(self) -> None:
        """A no-op round trip through the mailbox (proves the program is responsive)."""
        await self._command(mb.idle(), QUICK_TIMEOUT_S)

    # --- recovery -------------------------------------------------------------------------

    async def recover(self, timeout_s: float = RECOVERY_TIMEOUT_S) -> None:
        """After a protective stop: wait out the unlock delay, unlock, re-upload the program.

        E-stops are not recovered here (a person must release the button and re-power).
        """
        s = self.rtde.latest
        if s is not None and int(s["safety_mode"]) in SAFETY_ESTOP:  # type: ignore[arg-type]
            raise EmergencyStop("an e-stop needs a person: release it, then power on")
        if not self.dashboard.connected:
            await self.dashboard.connect()
        try:
            await self._recover(timeout_s)
        except TimeoutError as exc:
            if isinstance(exc, URError):
                raise
            raise CommandTimeout(
                f"protective-stop recovery not done within {timeout_s:g} s "
                f"(safety mode {self.rtde.latest and self.rtde.latest['safety_mode']})"
            ) from None

    async def _recover(self, timeout_s: float) -> None:
        async with asyncio.timeout(timeout_s):
            if self.last_stop_at is not None:
                wait = self.last_stop_at + self.config.unlock_delay_s - time.monotonic()
                if wait > 0:
                    await asyncio.sleep(wait)
            with contextlib.suppress(ControllerRefused):
                await self.dashboard.close_safety_popup()
            while True:
                try:
                    await self.dashboard.unlock_protective_stop()
                    break
                except ControllerRefused as exc:
                    if "5s" not in str(exc) and "5 s" not in str(exc):
                        raise
                    await asyncio.sleep(0.2)
            await self.rtde.wait_for(
                lambda st: int(st["safety_mode"]) in (SAFETY_NORMAL, SAFETY_REDUCED),  # type: ignore[arg-type]
                timeout_s,
            )
            with contextlib.suppress(ControllerRefused):
                await self.dashboard.stop()
            await self.upload_program()
