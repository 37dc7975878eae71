"""The fake UR controller: one clock, the arm, its modes, and the five servers.

Each cycle (500 Hz for 5.x, 125 Hz for 3.x, on absolute deadlines ``t0 + k·period``): check
watchdogs and step the running program (:mod:`~sdi_hw.fakes.ur.programs`), step the motion,
push the flange pose into the world, check the wrist force, record the cycle, publish RTDE
outputs (:mod:`~sdi_hw.fakes.ur.rtde_outputs`). The registers are the register bank's
(:mod:`~sdi_hw.fakes.ur.registers`). The servers and the URScript built-ins see the controller
only through the protocols of :mod:`~sdi_hw.fakes.ur.ports`.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable
from operator import attrgetter

import numpy as np

from sdi_hw.fakes.ur import kinematics
from sdi_hw.fakes.ur import primary_codec as pc
from sdi_hw.fakes.ur.clock import CycleClock
from sdi_hw.fakes.ur.compliance import Compliance
from sdi_hw.fakes.ur.dashboard import DashboardServer
from sdi_hw.fakes.ur.errors import IKError, ModelError
from sdi_hw.fakes.ur.eventlog import EventLog
from sdi_hw.fakes.ur.faults import Faults
from sdi_hw.fakes.ur.messages import StateMessages, ts_us
from sdi_hw.fakes.ur.models import CB3_MODEL, DEFAULT_MODEL, get_model
from sdi_hw.fakes.ur.modes import MOTION_ALLOWED, RobotMode
from sdi_hw.fakes.ur.motion import Idle, Motion, SpeedJ, SpeedL, Stop
from sdi_hw.fakes.ur.ports import Server
from sdi_hw.fakes.ur.primary import ScriptPort
from sdi_hw.fakes.ur.programs import ProgramRunner
from sdi_hw.fakes.ur.registers import RegisterBank
from sdi_hw.fakes.ur.rtde_outputs import Getter, OutputTable
from sdi_hw.fakes.ur.rtde_server import RTDEServer
from sdi_hw.fakes.ur.safety import SafetyState, tcp_force_base
from sdi_hw.fakes.ur.urscript.builtins import make_builtins
from sdi_hw.fakes.ur.urscript.parser import warm_up_parser
from sdi_hw.fakes.ur.versions import (
    Version,
    build_date,
    check_series,
    control_rate_hz,
    parse_version,
)
from sdi_hw.fakes.world.base import CellWorld
from sdi_hw.fakes.world.kinematic import KinematicWorld
from sdi_hw.geometry import pose_to_matrix

DEFAULT_PORTS = {"rtde": 0, "primary": 0, "secondary": 0, "realtime": 0, "dashboard": 0}
#: How far behind the clock may fall and still run every cycle (back to back, each one
#: published): a real controller's control thread never misses a cycle, only its network
#: output may come late. Past this the fake skips cycles instead, like a controller short of
#: CPU, and the skip shows as a jump in ``timestamp``.
CATCH_UP_S = 0.1
#: Stops after which ``play`` resumes the motion the program was waiting on.
RESUMABLE_CAUSES = frozenset({"protective_stop", "paused", "watchdog_pause"})
#: The joint configuration the arm starts in when the world's flange pose is unreachable.
HOME_Q = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])

# Bound once for the cycle: an Enum member looked up on its class costs ~0.2 µs on 3.11.
_RUNNING = RobotMode.RUNNING


class FakeURController:
    """A UR controller on loopback. ``model``: UR3e, UR5e, UR10e, UR16e or the CB3 UR10
    (default UR10e, or UR10 for a 3.x ``version``); ``version`` defaults to the model's
    software (5.x e-Series, 3.x CB3). ``await start()`` → ports; ``await stop()``."""

    def __init__(
        self,
        world: CellWorld | None = None,
        *,
        host: str = "127.0.0.1",
        ports: dict[str, int] | None = None,
        model: str | None = None,
        version: str | Version | None = None,
        force_limit_n: float = 150.0,
        unlock_delay_s: float = 5.0,
        powered: bool = True,
        remote_control: bool = True,
        input_release_delay_s: float = 0.0,
    ) -> None:
        self.world: CellWorld = world if world is not None else KinematicWorld()
        self.host = host
        self.requested_ports = {**DEFAULT_PORTS, **(ports or {})}
        given = None if version is None else parse_version(version)
        if model is None:  # the default arm, or the CB3 one for CB3 software
            model = CB3_MODEL if given is not None and given[0] < 5 else DEFAULT_MODEL
        try:
            self.model = get_model(model)
        except KeyError as exc:
            raise ModelError(exc.args[0]) from None
        self.kinematics = kinematics.for_model(self.model.name)
        self.version = parse_version(self.model.software) if given is None else given
        check_series(self.model, self.version)
        self.version_text = ".".join(str(x) for x in self.version)
        self.build_date = build_date(self.version)
        self.rate_hz = control_rate_hz(self.version)
        self.dt = 1.0 / self.rate_hz
        self.force_limit_n = force_limit_n
        self.remote_control = remote_control
        self.log = EventLog()
        self.faults = Faults(self)
        # arm
        self.tcp_offset = np.zeros(6)
        self.tcp_matrix = np.eye(4)
        self.payload_kg = float(getattr(getattr(self.world, "p", None), "tool_mass_kg", 0.0))
        self.payload_cog = [0.0, 0.0, 0.0]
        self.payload_inertia = [0.0] * 6
        self.gravity = [0.0, 0.0, 9.82]  # set_gravity: the direction of "up"
        self.q = self._initial_q()
        self.qd = np.zeros(6)
        self.qdd = np.zeros(6)
        self.flange_matrix = self.kinematics.forward(self.q)
        self.tcp_pose = kinematics.matrix_to_pose(self.flange_matrix @ self.tcp_matrix)
        self.tcp_twist = np.zeros(6)
        self.tcp_force = np.zeros(6)
        self.raw_wrench = np.zeros(6)
        #: ``zero_ftsensor``'s offset (base frame; None: never zeroed); ``ft_rtde_input_enable``.
        self.ft_zero: np.ndarray | None = None
        self.external_ft = False
        self.motion: Motion = Idle()
        #: Force mode, teach mode, freedrive (``compliance.py``); off until a program asks.
        self.compliance = Compliance()
        self._published_q: np.ndarray | None = None
        self.at_rest = True
        self.speed_fraction = 1.0
        self.digital_out = 0
        # clock
        self.cycle = 0
        self.timestamp = 0.0
        #: Time the motion advances this cycle: one period, or more after skipped cycles, so
        #: motion stays in step with ``timestamp`` (real time) when the fake is CPU-starved.
        self._dt_step = self.dt
        self._max_lag = max(1, round(CATCH_UP_S / self.dt))
        #: Cycles the clock could not run in time (the process was starved) and the longest
        #: such gap; a real controller short of CPU skips output packages the same way.
        self.skipped_cycles = 0
        self.longest_stall_s = 0.0
        self._clock: CycleClock | None = None
        self._cycle_waiters: list[asyncio.Future[None]] = []
        # modes, registers, program, RTDE outputs
        self.safety = SafetyState(self, powered=powered, unlock_delay_s=unlock_delay_s)
        self.registers = RegisterBank(self, self._set_speed_fraction, input_release_delay_s)
        self.programs = ProgramRunner(self, make_builtins(self), self.registers.input_updated)
        self._outputs = OutputTable(self, self.safety, self.programs, self.registers)
        # servers
        msgs = StateMessages(
            self, self.safety, self.programs, self.version, self.build_date, self.model
        )
        self.rtde = RTDEServer(self, self.registers)
        self.primary = ScriptPort("primary", msgs, self.programs, streams_state=True)
        self.secondary = ScriptPort("secondary", msgs, self.programs, streams_state=True)
        self.realtime = ScriptPort("realtime", msgs, self.programs, streams_state=False)
        self.dashboard = DashboardServer(self)
        #: The five servers by name, in the order they bind.
        self.servers: dict[str, Server] = {
            "rtde": self.rtde,
            "primary": self.primary,
            "secondary": self.secondary,
            "realtime": self.realtime,
            "dashboard": self.dashboard,
        }
        self.ports: dict[str, int] = {}

    # --- life cycle ---------------------------------------------------------------------

    async def start(self) -> dict[str, int]:
        """Bind every server and start the clock; returns the bound ports."""
        rp = self.requested_ports
        await asyncio.to_thread(warm_up_parser)  # build the LALR tables before the clock runs
        self.ports = {n: await srv.start(self.host, rp[n]) for n, srv in self.servers.items()}
        self._clock = CycleClock(self.dt, self._on_tick, self._max_lag)
        self._clock.start(asyncio.get_running_loop())
        return dict(self.ports)

    async def stop(self) -> None:
        if self._clock is not None:
            self._clock.stop()
            self._clock = None
        for srv in self.servers.values():
            await srv.stop()

    async def wait_until(self, predicate: Callable[[], bool], limit_s: float = 5.0) -> None:
        """Return once ``predicate()`` holds, checked after every cycle (for tests)."""
        async with asyncio.timeout(limit_s):
            while not predicate():
                fut: asyncio.Future[None] = asyncio.get_running_loop().create_future()
                self._cycle_waiters.append(fut)
                await fut

    def server_for(self, name: str) -> Server:
        return self.servers[name]

    def _initial_q(self) -> np.ndarray:
        try:
            t = np.asarray(self.world.flange_pose(), float)
            return self.kinematics.inverse(t, HOME_Q)
        except (IKError, AttributeError, ValueError):
            return HOME_Q.copy()

    def _on_tick(self, k: int) -> None:
        """Cycle ``k`` is due: run the cycles since the last one (back to back after a delay of
        up to :data:`CATCH_UP_S`; after a longer stall one step covering the gap, as a starved
        controller skips cycles and its ``timestamp`` jumps)."""
        n = k - self.cycle
        if n <= 0:
            return
        steps = n if n <= self._max_lag else 1
        if steps == 1 and n > 1:
            self.skipped_cycles += n - 1
            self.longest_stall_s = max(self.longest_stall_s, n * self.dt)
            self.log.add("cycles_skipped", self.timestamp, count=n - 1)
        for i in range(steps):
            kk = k - steps + 1 + i
            self._dt_step = (kk - self.cycle) * self.dt
            self.cycle = kk
            self.timestamp = kk * self.dt
            self._step()

    # --- one cycle ----------------------------------------------------------------------

    def _step(self) -> None:
        self.programs.step()
        self._step_motion()
        if self.compliance.mode is not None:
            self._step_compliance()
        self._publish_world()
        self.log.cycles.append(
            time.monotonic(), self.timestamp, self.q, self.qd, self.tcp_pose, self.tcp_twist
        )
        self.rtde.publish(self.cycle)
        if self._cycle_waiters:
            waiters, self._cycle_waiters = self._cycle_waiters, []
            for w in waiters:
                if not w.done():
                    w.set_result(None)

    def _step_motion(self) -> None:
        m = self.motion
        if isinstance(m, Idle):
            self.qd = np.zeros(6)
            self.at_rest = True
            return
        if not isinstance(m, Stop):
            s = self.safety
            if s.robot_mode != _RUNNING or s.safety_mode not in MOTION_ALLOWED:
                self.qd = np.zeros(6)
                return
        scale = 1.0 if isinstance(m, Stop | SpeedJ | SpeedL) else self.speed_fraction
        expires = getattr(m, "expires_cycle", None)
        if expires is not None and self.cycle > expires:
            self.begin_stop(
                getattr(m, "a", 1.0), tool_space=isinstance(m, SpeedL), cause="speed_timeout"
            )
            m = self.motion
        try:
            q_new = m.step(self.q, self.qd, self._dt_step * scale)
        except IKError:
            self.safety.protective_stop("inverse kinematics failed during motion")
            return
        kin = self.kinematics
        over = (q_new < kin.Q_MIN) | (q_new > kin.Q_MAX)
        if over.any():  # a joint at its limit stops there
            q_new = np.clip(q_new, kin.Q_MIN, kin.Q_MAX)
        qd_new = (q_new - self.q) / self._dt_step
        qd_new[over] = 0.0
        self.qdd = (qd_new - self.qd) / self._dt_step
        self.q, self.qd = q_new, qd_new
        self.at_rest = False
        if over.any():
            if isinstance(m, Stop):
                m.qd0[over] = 0.0
            else:
                self.safety.protective_stop("joint limit")
                return
        if m.done:
            if isinstance(m, Stop):
                self.qd = np.zeros(6)
                self.at_rest = True
                self.log.add("at_rest", self.timestamp, cause=m.cause)
            else:
                self.log.add("motion_end", self.timestamp, kind=m.kind)
            self.motion = Idle()

    def _step_compliance(self) -> None:
        """Displace the arm along the compliant axes by the wrench it feels (after the
        motion's own step: a motion keeps the other axes)."""
        s = self.safety
        if s.robot_mode != _RUNNING or s.safety_mode not in MOTION_ALLOWED:
            return
        tcp = self.kinematics.forward(self.q) @ self.tcp_matrix
        try:
            # One nominal period per cycle, even after a stall: one long step against a stiff
            # contact would overshoot it (the arm then complies slower in wall time, never harder).
            q_new = self.compliance.step(
                self.q, tcp, self.tcp_matrix, self.tcp_force, self.dt, self.kinematics
            )
        except IKError:
            self.compliance.end()
            self.safety.protective_stop("inverse kinematics failed in force mode")
            return
        if q_new is not self.q:
            self.qd = self.qd + (q_new - self.q) / self._dt_step
            self.q = q_new
            self.at_rest = False

    def _publish_world(self) -> None:
        # forward kinematics, the twist and the world's (validating) pose push only when q moved
        if self._published_q is None or not np.array_equal(self._published_q, self.q):
            flange = self.kinematics.forward(self.q)
            tcp = flange @ self.tcp_matrix
            prev = self.flange_matrix @ self.tcp_matrix
            inv_dt = 1.0 / self._dt_step
            (a0, a1, a2, ax), (b0, b1, b2, bx), (c0, c1, c2, cx), _ = tcp.tolist()
            dx, ex, fx = prev[:3, 3].tolist()
            # the turn since the last cycle, R_tcp · R_prevᵀ
            turn = (tcp[:3, :3] @ prev[:3, :3].T).tolist()
            wx, wy, wz = kinematics.rotvec_list(turn)
            self.tcp_twist = np.array(
                [
                    (ax - dx) * inv_dt,
                    (bx - ex) * inv_dt,
                    (cx - fx) * inv_dt,
                    wx * inv_dt,
                    wy * inv_dt,
                    wz * inv_dt,
                ]
            )
            self.flange_matrix = flange
            rx, ry, rz = kinematics.rotvec_list([[a0, a1, a2], [b0, b1, b2], [c0, c1, c2]])
            self.tcp_pose = np.array([ax, bx, cx, rx, ry, rz])
            self.world.set_flange_pose(flange)
            self._published_q = self.q.copy()
        elif self.tcp_twist.any():
            self.tcp_twist = np.zeros(6)
        flange = self.flange_matrix
        self.raw_wrench = np.asarray(self.world.wrist_wrench(), float)
        # ft_rtde_input_enable: the RTDE input external_force_torque replaces the sensor
        sensed = self.raw_wrench if not self.external_ft else self.registers.external_wrench()
        self.tcp_force = tcp_force_base(sensed, flange[:3, :3], self.payload_kg)
        if self.ft_zero is not None:
            self.tcp_force = self.tcp_force - self.ft_zero
        fx_, fy_, fz_ = self.tcp_force[:3].tolist()
        if math.sqrt(fx_ * fx_ + fy_ * fy_ + fz_ * fz_) > self.force_limit_n:
            self.safety.protective_stop("force limit")  # a no-op outside NORMAL

    # --- motion API (used by built-ins) -------------------------------------------------

    def start_motion(self, m: Motion, expires: int | None = None) -> None:
        if self.motion is not m:
            old = self.motion
            if hasattr(old, "expires_cycle"):
                old.expires_cycle = None
            self.motion = m
            self.log.add("motion_start", self.timestamp, kind=m.kind)
        m.expires_cycle = expires  # type: ignore[attr-defined]
        self.at_rest = False

    def expire_speed(self, m: Motion) -> None:
        """A speed command returned: without a new one next cycle the arm decelerates."""
        m.expires_cycle = self.cycle + 1  # type: ignore[attr-defined]

    def begin_stop(self, a: float, tool_space: bool, cause: str) -> None:
        """Begin a linear deceleration to rest (logs ``decel_start``)."""
        if isinstance(self.motion, Idle) and not np.any(self.qd):
            self.at_rest = True
            return
        # a paused program resumes an interrupted motion on ``play`` (re-planned from here)
        self.motion.interrupted = cause in RESUMABLE_CAUSES  # type: ignore[attr-defined]
        if tool_space:
            speed = float(np.linalg.norm(self.tcp_twist[:3]))
            if speed < 1e-9:
                speed = float(np.max(np.abs(self.qd)))
        else:
            speed = float(np.max(np.abs(self.qd)))
        self.motion = Stop(self.qd, a, speed, cause)
        self.at_rest = False
        self.log.add("decel_start", self.timestamp, cause=cause)

    def set_tcp(self, pose: np.ndarray) -> None:
        self.tcp_offset = np.asarray(pose, float)
        self.tcp_matrix = pose_to_matrix(self.tcp_offset)
        self.tcp_pose = kinematics.matrix_to_pose(self.flange_matrix @ self.tcp_matrix)

    def zero_ft(self) -> None:
        """``zero_ftsensor()``: later readings are relative to this one."""
        self.ft_zero = (
            self.tcp_force.copy() if self.ft_zero is None else self.ft_zero + self.tcp_force
        )

    def use_external_ft(self, on: bool) -> None:
        """``ft_rtde_input_enable``: the wrench from the RTDE input ``external_force_torque``
        (what an external sensor measures, flange frame), or from the built-in sensor."""
        self.external_ft = on

    def textmsg(self, text: str) -> None:
        self.log.add("textmsg", self.timestamp, text=text)
        self.broadcast(pc.text_message(self.ts_us(), text))

    def _set_speed_fraction(self, fraction: float) -> None:
        """The RTDE speed slider moved (an input package of the register bank)."""
        self.speed_fraction = fraction

    def output_getter(self, name: str) -> Getter:
        """The RTDE output table's getter for ``name`` (the RTDE server's recipes)."""
        return self._outputs.getter(name)

    def refuses_scripts(self) -> bool:
        """The program runner asks: refuse this script (a fault hook, or Local control)?"""
        return self.faults.take_script_rejection() or not self.remote_control

    # --- the parts' state under the names tests and tools read ------------------------

    robot_mode = property(attrgetter("safety.robot_mode"))
    safety_mode = property(attrgetter("safety.safety_mode"))
    pstop_time = property(attrgetter("safety.pstop_time"))
    unlock_delay_s = property(attrgetter("safety.unlock_delay_s"))
    runtime_state = property(attrgetter("programs.runtime_state"))
    program_name = property(attrgetter("programs.program_name"))
    in_int = property(attrgetter("registers.in_int"))
    in_double = property(attrgetter("registers.in_double"))
    in_bool = property(attrgetter("registers.in_bool"))
    out_int = property(attrgetter("registers.out_int"))
    out_double = property(attrgetter("registers.out_double"))
    out_bool = property(attrgetter("registers.out_bool"))
    input_owner = property(attrgetter("registers.input_owner"))

    # --- primary-interface messages -----------------------------------------------------

    def ts_us(self) -> int:
        return ts_us(self.timestamp)

    def broadcast(self, data: bytes) -> None:
        self.primary.broadcast(data)
        self.secondary.broadcast(data)
