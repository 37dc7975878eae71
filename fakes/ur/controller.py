"""The fake UR controller: one clock, the arm, the program, and the five servers.

Each cycle (500 Hz for 5.x, 125 Hz for 3.x, on absolute deadlines ``t0 + k·period``): check
watchdogs, step the running program, step the motion, push the flange pose into the world,
check the wrist force, record the cycle, publish RTDE outputs.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from sdi_hw.fakes.ur import kinematics
from sdi_hw.fakes.ur import primary_codec as pc
from sdi_hw.fakes.ur import safety as sf
from sdi_hw.fakes.ur.clock import CycleClock
from sdi_hw.fakes.ur.dashboard import DashboardServer
from sdi_hw.fakes.ur.eventlog import EventLog
from sdi_hw.fakes.ur.faults import Faults
from sdi_hw.fakes.ur.kinematics import IKError
from sdi_hw.fakes.ur.motion import Idle, Motion, SpeedJ, SpeedL, Stop
from sdi_hw.fakes.ur.primary import ScriptPort
from sdi_hw.fakes.ur.rtde_server import RTDEServer
from sdi_hw.fakes.ur.urscript.builtins import make_builtins
from sdi_hw.fakes.ur.urscript.interpreter import Halt, Interpreter
from sdi_hw.fakes.ur.urscript.parser import CompileError, compile_program, warm_up_parser
from sdi_hw.fakes.ur.urscript.values import ScriptRuntimeError
from sdi_hw.fakes.world.base import CellWorld
from sdi_hw.fakes.world.kinematic import KinematicWorld
from sdi_hw.geometry import pose_to_matrix

VERSIONS: dict[str, tuple[int, int, int, int]] = {
    "5.x": (5, 11, 1, 108318),
    "3.x": (3, 15, 7, 106331),
}
BUILD_DATES = {5: "Dec 06 2021", 3: "Sep 20 2021"}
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


def parse_version(v: str | tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    if isinstance(v, tuple):
        return v
    if v in VERSIONS:
        return VERSIONS[v]
    parts = [int(p) for p in v.split(".")]
    if len(parts) != 4:
        raise ValueError(f"controller version {v!r}: use 5.x, 3.x or a.b.c.d")
    return (parts[0], parts[1], parts[2], parts[3])


class FakeURController:
    """A UR10 controller on loopback. ``await start()`` → ports; ``await stop()``."""

    def __init__(
        self,
        world: CellWorld | None = None,
        *,
        host: str = "127.0.0.1",
        ports: dict[str, int] | None = None,
        version: str | tuple[int, int, int, int] = "5.x",
        force_limit_n: float = 150.0,
        unlock_delay_s: float = 5.0,
        powered: bool = True,
        remote_control: bool = True,
        input_release_delay_s: float = 0.0,
    ) -> None:
        self.world: CellWorld = world if world is not None else KinematicWorld()
        self.host = host
        self.requested_ports = {**DEFAULT_PORTS, **(ports or {})}
        self.version = parse_version(version)
        self.version_text = ".".join(str(x) for x in self.version)
        self.build_date = BUILD_DATES.get(self.version[0], "Jan 01 2024")
        self.rate_hz = 500.0 if self.version[0] >= 5 else 125.0
        self.dt = 1.0 / self.rate_hz
        self.force_limit_n = force_limit_n
        self.unlock_delay_s = unlock_delay_s
        self.remote_control = remote_control
        self.input_release_delay_s = input_release_delay_s
        self.log = EventLog()
        self.faults = Faults(self)
        # arm
        self.tcp_offset = np.zeros(6)
        self.tcp_matrix = np.eye(4)
        self.payload_kg = float(getattr(getattr(self.world, "p", None), "tool_mass_kg", 0.0))
        self.payload_cog = [0.0, 0.0, 0.0]
        self.q = self._initial_q()
        self.qd = np.zeros(6)
        self.qdd = np.zeros(6)
        self.flange_matrix = kinematics.forward(self.q)
        self.tcp_pose = kinematics.matrix_to_pose(self.flange_matrix @ self.tcp_matrix)
        self.tcp_twist = np.zeros(6)
        self.tcp_force = np.zeros(6)
        self.raw_wrench = np.zeros(6)
        self.motion: Motion = Idle()
        self._published_q: np.ndarray | None = None
        self.at_rest = True
        self.speed_fraction = 1.0
        self.digital_out = 0
        # modes
        self.robot_mode = sf.RUNNING if powered else sf.POWER_OFF
        self.safety_mode = sf.NORMAL
        self.runtime_state = sf.STOPPED
        self.pstop_time = 0.0
        # program
        self.interp: Interpreter | None = None
        self.program_name = ""
        self.secondaries: list[Interpreter] = []
        self.watchdogs: dict[str, tuple[float, str, float]] = {}
        self.input_updated: dict[str, float] = {}
        # registers
        self.in_int = [0] * 48
        self.in_double = [0.0] * 48
        self.in_bool = [False] * 128
        self.out_int = [0] * 48
        self.out_double = [0.0] * 48
        self.out_bool = [False] * 128
        self.input_owner: dict[str, object] = {}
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
        self.rtde = RTDEServer(self)
        self.primary = ScriptPort(self, "primary", streams_state=True)
        self.secondary = ScriptPort(self, "secondary", streams_state=True)
        self.realtime = ScriptPort(self, "realtime", streams_state=False)
        self.dashboard = DashboardServer(self)
        self.ports: dict[str, int] = {}
        self._getters = self._make_getters()
        self._builtins = make_builtins(self)
        self._known = frozenset(self._builtins)

    # --- life cycle ---------------------------------------------------------------------

    async def start(self) -> dict[str, int]:
        """Bind every server and start the clock; returns the bound ports."""
        rp = self.requested_ports
        await asyncio.to_thread(warm_up_parser)  # build the LALR tables before the clock runs
        self.ports = {
            "rtde": await self.rtde.start(self.host, rp["rtde"]),
            "primary": await self.primary.start(self.host, rp["primary"]),
            "secondary": await self.secondary.start(self.host, rp["secondary"]),
            "realtime": await self.realtime.start(self.host, rp["realtime"]),
            "dashboard": await self.dashboard.start(self.host, rp["dashboard"]),
        }
        self._clock = CycleClock(self.dt, self._on_tick, self._max_lag)
        self._clock.start(asyncio.get_running_loop())
        return dict(self.ports)

    async def stop(self) -> None:
        if self._clock is not None:
            self._clock.stop()
            self._clock = None
        for srv in (self.rtde, self.primary, self.secondary, self.realtime, self.dashboard):
            await srv.stop()

    async def wait_until(self, predicate: Callable[[], bool], limit_s: float = 5.0) -> None:
        """Return once ``predicate()`` holds, checked after every cycle (for tests)."""
        async with asyncio.timeout(limit_s):
            while not predicate():
                fut: asyncio.Future[None] = asyncio.get_running_loop().create_future()
                self._cycle_waiters.append(fut)
                await fut

    def server_for(self, name: str) -> Any:
        return {
            "rtde": self.rtde,
            "primary": self.primary,
            "secondary": self.secondary,
            "realtime": self.realtime,
            "dashboard": self.dashboard,
        }[name]

    def _initial_q(self) -> np.ndarray:
        try:
            t = np.asarray(self.world.flange_pose(), float)
            return kinematics.inverse(t, HOME_Q)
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
        self._check_watchdogs()
        if self.interp is not None and self.runtime_state == sf.PLAYING:
            self._step_program(self.interp, primary=True)
        for sec in list(self.secondaries):
            self._step_program(sec, primary=False)
        self._step_motion()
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

    def _step_program(self, interp: Interpreter, primary: bool) -> None:
        try:
            interp.step()
        except ScriptRuntimeError as exc:
            self._report_runtime(exc, interp.program.name)
            if primary:
                self._end_program()
            else:
                self.secondaries.remove(interp)
            return
        except Halt:
            pass
        if interp.finished:
            if primary:
                self._end_program()
            elif interp in self.secondaries:
                self.secondaries.remove(interp)

    def _can_move(self) -> bool:
        return self.robot_mode == sf.RUNNING and self.safety_mode in (sf.NORMAL, 2)

    def _step_motion(self) -> None:
        m = self.motion
        if isinstance(m, Idle):
            self.qd = np.zeros(6)
            self.at_rest = True
            return
        if not isinstance(m, Stop) and not self._can_move():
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
            self.protective_stop("inverse kinematics failed during motion")
            return
        over = (q_new < kinematics.Q_MIN) | (q_new > kinematics.Q_MAX)
        if over.any():  # a joint at its limit stops there
            q_new = np.clip(q_new, kinematics.Q_MIN, kinematics.Q_MAX)
        qd_new = (q_new - self.q) / self._dt_step
        qd_new[over] = 0.0
        self.qdd = (qd_new - self.qd) / self._dt_step
        self.q, self.qd = q_new, qd_new
        self.at_rest = False
        if over.any():
            if isinstance(m, Stop):
                m.qd0[over] = 0.0
            else:
                self.protective_stop("joint limit")
                return
        if m.done:
            if isinstance(m, Stop):
                self.qd = np.zeros(6)
                self.at_rest = True
                self.log.add("at_rest", self.timestamp, cause=m.cause)
            else:
                self.log.add("motion_end", self.timestamp, kind=m.kind)
            self.motion = Idle()

    def _publish_world(self) -> None:
        # forward kinematics, the twist and the world's (validating) pose push only when q moved
        if self._published_q is None or not np.array_equal(self._published_q, self.q):
            flange = kinematics.forward(self.q)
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
        self.tcp_force = sf.tcp_force_base(self.raw_wrench, flange[:3, :3], self.payload_kg)
        fx_, fy_, fz_ = self.tcp_force[:3].tolist()
        if (
            self.safety_mode == sf.NORMAL
            and math.sqrt(fx_ * fx_ + fy_ * fy_ + fz_ * fz_) > self.force_limit_n
        ):
            self.protective_stop("force limit")

    # --- motion API (used by built-ins) -------------------------------------------------

    def start_motion(self, m: Motion, expires: int | None = None) -> None:
        if self.motion is not m:
            old = self.motion
            if hasattr(old, "expires_cycle"):
                old.expires_cycle = None  # type: ignore[attr-defined]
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
        return None

    def textmsg(self, text: str) -> None:
        self.log.add("textmsg", self.timestamp, text=text)
        self._broadcast(pc.text_message(self._ts_us(), text))

    def set_watchdog(self, name: str, freq: float, action: str) -> None:
        if name not in self._known_inputs():
            raise ScriptRuntimeError(f"rtde_set_watchdog: unknown input {name!r}")
        if freq <= 0:
            raise ScriptRuntimeError("rtde_set_watchdog: min_frequency must be > 0")
        self.watchdogs[name] = (freq, action, time.monotonic())

    def _known_inputs(self) -> set[str]:
        from sdi_hw.fakes.ur.variables import INPUTS

        return set(INPUTS)

    def _check_watchdogs(self) -> None:
        if not self.watchdogs or self.runtime_state != sf.PLAYING:
            return
        now = time.monotonic()
        for name, (freq, action, armed) in list(self.watchdogs.items()):
            last = max(self.input_updated.get(name, 0.0), armed)
            if action != "ignore" and now - last > 1.0 / freq:
                self.log.add("watchdog", self.timestamp, variable=name, action=action)
                self.textmsg(f"RTDE watchdog: {name} not updated at {freq:g} Hz")
                if action == "stop":
                    self.begin_stop(sf.PROGRAM_STOP_DECEL_RAD_S2, False, "watchdog")
                    self._end_program(decel=False)
                else:
                    self.begin_stop(sf.PROGRAM_STOP_DECEL_RAD_S2, False, "watchdog_pause")
                    self.runtime_state = sf.PAUSED
                return

    # --- safety -------------------------------------------------------------------------

    def protective_stop(self, reason: str) -> None:
        if self.safety_mode != sf.NORMAL:
            return
        self.safety_mode = sf.PROTECTIVE_STOP
        self.pstop_time = time.monotonic()
        self.log.add("protective_stop", self.timestamp, reason=reason)
        self.begin_stop(sf.PSTOP_DECEL_RAD_S2, False, "protective_stop")
        if self.runtime_state == sf.PLAYING:
            self.runtime_state = sf.PAUSED
        ts = self._ts_us()
        self._broadcast(
            pc.error_code(ts, sf.PSTOP_CODE, 0, pc.WARNING_LEVEL, f"Protective stop: {reason}")
        )
        self._broadcast(pc.safety_mode_message(ts, sf.PSTOP_CODE, 0, sf.PROTECTIVE_STOP))

    def estop(self) -> None:
        self.safety_mode = sf.ROBOT_EMERGENCY_STOP
        self.log.add("estop", self.timestamp)
        self.begin_stop(sf.ESTOP_DECEL_RAD_S2, False, "estop")
        self._end_program(decel=False)
        self.robot_mode = sf.POWER_OFF
        self._broadcast(pc.safety_mode_message(self._ts_us(), 187, 0, sf.ROBOT_EMERGENCY_STOP))

    def release_estop(self) -> None:
        if self.safety_mode == sf.ROBOT_EMERGENCY_STOP:
            self.safety_mode = sf.NORMAL
            self.log.add("estop_released", self.timestamp)

    def unlock_protective_stop(self) -> None:
        if self.safety_mode == sf.PROTECTIVE_STOP:
            self.safety_mode = sf.NORMAL
            self.log.add("protective_stop_unlocked", self.timestamp)

    def restart_safety(self) -> None:
        self.safety_mode = sf.NORMAL
        self.robot_mode = sf.POWER_OFF
        self._end_program()

    def power_on(self) -> None:
        if self.robot_mode == sf.POWER_OFF and self.safety_mode == sf.NORMAL:
            self.robot_mode = sf.IDLE

    def power_off(self) -> None:
        self._end_program()
        self.robot_mode = sf.POWER_OFF

    def brake_release(self) -> None:
        if self.safety_mode != sf.NORMAL:
            return
        self.robot_mode = sf.RUNNING

    # --- programs -----------------------------------------------------------------------

    def submit_script(self, text: str, port: str) -> None:
        """A script arrived on 30001–30003: compile it and run it (replacing the program)."""
        self.log.add("script_received", self.timestamp, port=port, size=len(text))
        ts = self._ts_us()
        if self.faults.reject_scripts or not self.remote_control:
            if self.faults.reject_scripts:
                self.faults.reject_scripts -= 1
            self.log.add("script_rejected", self.timestamp, port=port)
            self._broadcast(
                pc.error_code(
                    ts, 210, 0, pc.VIOLATION_LEVEL, "Script refused: not in Remote Control"
                )
            )
            return
        try:
            program = compile_program(text, self._known)
        except CompileError as exc:
            self.log.add(
                "compile_error", self.timestamp, text=exc.text, line=exc.line, column=exc.column
            )
            self._broadcast(pc.runtime_exception(ts, exc.line, exc.column, exc.text))
            return
        interp = Interpreter(program, self._builtins)
        if program.secondary:
            self.secondaries.append(interp)
            return
        if self.interp is not None:
            self._end_program(decel=True)
        if self.robot_mode != sf.RUNNING or self.safety_mode != sf.NORMAL:
            text_ = "Program cannot start: robot is not running or not in normal safety mode"
            self._broadcast(pc.runtime_exception(ts, 0, 0, text_))
            self.log.add("runtime_exception", self.timestamp, text=text_, line=0, column=0)
            return
        self.interp = interp
        self.program_name = program.name
        self.runtime_state = sf.PLAYING
        self.watchdogs.clear()
        self.log.add("program_started", self.timestamp, name=program.name)
        self._broadcast(pc.key_message(ts, 0, 0, "PROGRAM_XXX_STARTED", program.name))

    def _report_runtime(self, exc: ScriptRuntimeError, name: str) -> None:
        self.log.add(
            "runtime_exception",
            self.timestamp,
            text=exc.text,
            line=exc.line,
            column=exc.column,
            program=name,
        )
        self._broadcast(pc.runtime_exception(self._ts_us(), exc.line, exc.column, exc.text))

    def _end_program(self, decel: bool = True) -> None:
        interp = self.interp
        if interp is None:
            return
        interp.kill()
        self.interp = None
        self.runtime_state = sf.STOPPED
        self.watchdogs.clear()
        if decel and not isinstance(self.motion, Idle | Stop):
            self.begin_stop(sf.PROGRAM_STOP_DECEL_RAD_S2, False, "program_stopped")
        self.log.add("program_stopped", self.timestamp, name=interp.program.name)
        self._broadcast(
            pc.key_message(self._ts_us(), 0, 0, "PROGRAM_XXX_STOPPED", interp.program.name)
        )

    def play(self) -> bool:
        if self.interp is None or self.safety_mode != sf.NORMAL or self.robot_mode != sf.RUNNING:
            return False
        self.runtime_state = sf.PLAYING
        return True

    def pause(self) -> bool:
        if self.runtime_state != sf.PLAYING:
            return False
        self.runtime_state = sf.PAUSED
        self.begin_stop(sf.PROGRAM_STOP_DECEL_RAD_S2, False, "paused")
        return True

    def stop_program(self, why: str) -> bool:
        self._end_program()
        return True

    # --- RTDE inputs and outputs --------------------------------------------------------

    def input_free(self, name: str, conn: object) -> bool:
        owner = self.input_owner.get(name)
        return owner is None or owner is conn

    def claim_input(self, name: str, conn: object) -> None:
        self.input_owner[name] = conn

    def release_inputs(self, conn: object) -> None:
        """A connection closed: free its inputs (after ``input_release_delay_s``, as a real
        controller may hold them for a moment, spec §1.5)."""

        def release() -> None:
            for n in [n for n, c in self.input_owner.items() if c is conn]:
                del self.input_owner[n]

        if self.input_release_delay_s > 0:
            asyncio.get_running_loop().call_later(self.input_release_delay_s, release)
        else:
            release()

    def apply_inputs(self, names: list[str], values: list[Any], recipe_id: int) -> None:
        now = time.monotonic()
        slider_mask = None
        slider: float | None = None
        for n, v in zip(names, values, strict=True):
            self.input_updated[n] = now
            if n.startswith("input_int_register_"):
                self.in_int[int(n[19:])] = v
            elif n.startswith("input_double_register_"):
                self.in_double[int(n[22:])] = v
            elif n.startswith("input_bit_register_"):
                self.in_bool[int(n[19:])] = bool(v)
            elif n == "input_bit_registers0_to_31":
                for i in range(32):
                    self.in_bool[i] = bool(v >> i & 1)
            elif n == "input_bit_registers32_to_63":
                for i in range(32):
                    self.in_bool[32 + i] = bool(v >> i & 1)
            elif n == "speed_slider_mask":
                slider_mask = v
            elif n == "speed_slider_fraction":
                slider = float(v)
        if slider is not None and (slider_mask or 0) & 1:
            self.speed_fraction = min(1.0, max(0.0, slider))
        self.log.add("rtde_input", self.timestamp, recipe_id=recipe_id, names=names)

    def output_getter(self, name: str) -> Callable[[], Any]:
        g = self._getters.get(name)
        if g is not None:
            return g
        for prefix, arr in (
            ("output_int_register_", self.out_int),
            ("output_double_register_", self.out_double),
            ("output_bit_register_", self.out_bool),
        ):
            if name.startswith(prefix):
                idx = int(name[len(prefix) :])
                return lambda arr=arr, idx=idx: arr[idx]
        from sdi_hw.fakes.ur.variables import OUTPUTS

        t = OUTPUTS[name]
        zero: Any = (
            [0.0] * 6
            if t == "VECTOR6D"
            else [0] * 6
            if t.startswith("VECTOR6")
            else [0.0] * 3
            if t == "VECTOR3D"
            else 0.0
            if t == "DOUBLE"
            else False
            if t == "BOOL"
            else 0
        )
        return lambda: zero

    def _make_getters(self) -> dict[str, Callable[[], Any]]:
        def bits(lo: int) -> Callable[[], int]:
            return lambda: sum(1 << i for i in range(32) if self.out_bool[lo + i])

        def robot_status() -> int:
            b = 1 if self.robot_mode in (4, 5, 7) else 0
            return b | (2 if self.runtime_state == sf.PLAYING else 0)

        return {
            "timestamp": lambda: self.timestamp,
            "target_q": lambda: self.q,
            "target_qd": lambda: self.qd,
            "target_qdd": lambda: self.qdd,
            "actual_q": lambda: self.q,
            "actual_qd": lambda: self.qd,
            "actual_TCP_pose": lambda: self.tcp_pose,
            "actual_TCP_speed": lambda: self.tcp_twist,
            "actual_TCP_force": lambda: self.tcp_force,
            "target_TCP_pose": lambda: self.tcp_pose,
            "target_TCP_speed": lambda: self.tcp_twist,
            "ft_raw_wrench": lambda: self.raw_wrench,
            "robot_mode": lambda: self.robot_mode,
            "joint_mode": lambda: [253 if self.robot_mode == sf.RUNNING else 236] * 6,
            "safety_mode": lambda: self.safety_mode,
            "safety_status": lambda: self.safety_mode,
            "runtime_state": lambda: self.runtime_state,
            "speed_scaling": lambda: self.speed_fraction,
            "target_speed_fraction": lambda: self.speed_fraction,
            "robot_status_bits": robot_status,
            "safety_status_bits": lambda: sf.safety_status_bits(self.safety_mode),
            "actual_digital_output_bits": lambda: self.digital_out,
            "payload": lambda: self.payload_kg,
            "payload_cog": lambda: self.payload_cog,
            "tcp_offset": lambda: self.tcp_offset,
            "joint_temperatures": lambda: [30.0] * 6,
            "actual_main_voltage": lambda: 48.0,
            "actual_robot_voltage": lambda: 48.0,
            "actual_joint_voltage": lambda: [48.0] * 6,
            "actual_execution_time": lambda: 0.3,
            "output_bit_registers0_to_31": bits(0),
            "output_bit_registers32_to_63": bits(32),
        }

    # --- primary-interface messages -----------------------------------------------------

    def _ts_us(self) -> int:
        return int(self.timestamp * 1e6)

    def _broadcast(self, data: bytes) -> None:
        self.primary.broadcast(data)
        self.secondary.broadcast(data)

    def version_message(self) -> bytes:
        return pc.version_message(self._ts_us(), self.version, self.build_date)

    def robot_state_message(self) -> bytes:
        return pc.robot_state(
            self._ts_us(),
            power_on=self.robot_mode in (4, 5, 7),
            estopped=self.safety_mode in (6, 7),
            pstopped=self.safety_mode == sf.PROTECTIVE_STOP,
            running=self.runtime_state == sf.PLAYING,
            paused=self.runtime_state == sf.PAUSED,
            robot_mode=self.robot_mode,
            speed_fraction=self.speed_fraction,
            q=self.q,
            qd=self.qd,
            tcp_pose=self.tcp_pose,
            tcp_offset=self.tcp_offset,
        )
