"""What each part of the fake controller needs from the rest, as ``typing.Protocol``s.

The servers (RTDE, dashboard, primary/secondary/real-time), the URScript built-ins, the program
runner, the RTDE output table and the fault hooks are typed against these, never against
:mod:`sdi_hw.fakes.ur.controller`, which builds them all; so nothing imports the controller
but its users, and the package has no import cycle. A protocol is only a type: at run time
each part holds the controller (or the register bank, or the program runner) itself, and the
500 Hz cycle reads their attributes directly, as before.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from sdi_hw.fakes.ur.compliance import Compliance
from sdi_hw.fakes.ur.eventlog import EventLog
from sdi_hw.fakes.ur.kinematics import Kinematics
from sdi_hw.fakes.ur.models import RobotModel
from sdi_hw.fakes.ur.motion import Motion


class Clocked(Protocol):
    """The event log and the controller time every part stamps its events with."""

    @property
    def log(self) -> EventLog: ...
    @property
    def timestamp(self) -> float: ...


# --- the register bank ------------------------------------------------------------------


class RegisterFile(Protocol):
    """The general-purpose registers, as URScript reads and writes them (element by element)."""

    @property
    def in_int(self) -> list[int]: ...
    @property
    def in_double(self) -> list[float]: ...
    @property
    def in_bool(self) -> list[bool]: ...
    @property
    def out_int(self) -> list[int]: ...
    @property
    def out_double(self) -> list[float]: ...
    @property
    def out_bool(self) -> list[bool]: ...


class RTDEInputs(Protocol):
    """The register bank as the RTDE server sees it: input ownership and input packages."""

    def input_free(self, name: str, conn: object) -> bool: ...
    def claim_input(self, name: str, conn: object) -> None: ...
    def release_inputs(self, conn: object) -> None: ...
    def apply_inputs(self, names: list[str], values: list[Any], recipe_id: int) -> None: ...


# --- the RTDE table ---------------------------------------------------------------------


class RTDETable(Clocked, Protocol):
    """What the RTDE server reads: the version, the control rate and a getter per output."""

    @property
    def version(self) -> tuple[int, int, int, int]: ...
    @property
    def rate_hz(self) -> float: ...
    def output_getter(self, name: str) -> Callable[[], Any]: ...


class ProgramState(Protocol):
    """The running program as the RTDE outputs, the dashboard and ROBOT_STATE report it."""

    @property
    def runtime_state(self) -> int: ...
    @property
    def program_name(self) -> str: ...


class ModeState(Protocol):
    """The robot and safety modes, as the RTDE outputs and ROBOT_STATE report them."""

    @property
    def robot_mode(self) -> int: ...
    @property
    def safety_mode(self) -> int: ...


class ArmState(Protocol):
    """The arm's joints and TCP and the speed slider, as reports and URScript read them."""

    @property
    def q(self) -> np.ndarray: ...
    @property
    def qd(self) -> np.ndarray: ...
    @property
    def tcp_pose(self) -> np.ndarray: ...
    @property
    def tcp_twist(self) -> np.ndarray: ...
    @property
    def tcp_force(self) -> np.ndarray: ...
    @property
    def tcp_offset(self) -> np.ndarray: ...
    @property
    def speed_fraction(self) -> float: ...


class RobotState(ArmState, Clocked, Protocol):
    """The arm, as the RTDE output table (each cycle) and ROBOT_STATE read it."""

    @property
    def qdd(self) -> np.ndarray: ...
    @property
    def raw_wrench(self) -> np.ndarray: ...
    @property
    def digital_out(self) -> int: ...
    @property
    def payload_kg(self) -> float: ...
    @property
    def payload_cog(self) -> list[float]: ...


# --- URScript -----------------------------------------------------------------------------


class Watchdogs(Protocol):
    """``rtde_set_watchdog``: the program runner watches an RTDE input's update rate."""

    def set_watchdog(self, name: str, freq: float, action: str) -> None: ...


class ScriptHost(ArmState, Clocked, Protocol):
    """What the URScript built-ins use: the arm's state, its motion commands, the registers."""

    payload_kg: float
    payload_cog: list[float]
    digital_out: int
    gravity: list[float]
    payload_inertia: list[float]

    @property
    def dt(self) -> float: ...
    @property
    def kinematics(self) -> Kinematics: ...  # the arm model's
    @property
    def tcp_matrix(self) -> np.ndarray: ...
    @property
    def flange_matrix(self) -> np.ndarray: ...
    @property
    def motion(self) -> Motion: ...
    @property
    def at_rest(self) -> bool: ...
    @property
    def registers(self) -> RegisterFile: ...
    @property
    def programs(self) -> Watchdogs: ...
    @property
    def safety(self) -> SafetyStops: ...
    def start_motion(self, m: Motion, expires: int | None = None) -> None: ...
    def expire_speed(self, m: Motion) -> None: ...
    def begin_stop(self, a: float, tool_space: bool, cause: str) -> None: ...
    def set_tcp(self, pose: np.ndarray) -> None: ...
    def zero_ft(self) -> None: ...
    def use_external_ft(self, on: bool) -> None: ...
    @property
    def compliance(self) -> Compliance: ...
    def textmsg(self, text: str) -> None: ...


class RunGate(Protocol):
    """Whether a program may start or resume (the safety state's answer)."""

    def can_run_program(self) -> bool: ...


class Announcer(Clocked, Protocol):
    """Robot messages to every primary and secondary client, stamped with controller time."""

    def broadcast(self, data: bytes) -> None: ...
    def ts_us(self) -> int: ...  # the controller time in µs, as robot messages carry it


class ProgramHost(Announcer, Protocol):
    """What the program runner needs from the controller around the programs it runs."""

    @property
    def motion(self) -> Motion: ...
    @property
    def safety(self) -> RunGate: ...
    def refuses_scripts(self) -> bool: ...  # refuse this script (Local control, a fault)?
    def begin_stop(self, a: float, tool_space: bool, cause: str) -> None: ...
    def textmsg(self, text: str) -> None: ...


# --- safety -------------------------------------------------------------------------------


class ProgramStops(Protocol):
    """What a safety event does to the program: pause it, or end it."""

    def pause_on_stop(self) -> None: ...
    def end(self, decel: bool = True) -> None: ...


class SafetyHost(Announcer, Protocol):
    """What the safety state machine acts on: the arm's deceleration and the program."""

    @property
    def programs(self) -> ProgramStops: ...
    def begin_stop(self, a: float, tool_space: bool, cause: str) -> None: ...


class SafetyStops(Protocol):
    """The safety events a fault hook or a script can cause."""

    def protective_stop(self, reason: str) -> None: ...
    def estop(self) -> None: ...
    def release_estop(self) -> None: ...


class SafetyPanel(ModeState, Protocol):
    """The safety state as the dashboard reads and commands it."""

    @property
    def pstop_time(self) -> float: ...
    @property
    def unlock_delay_s(self) -> float: ...
    def power_on(self) -> None: ...
    def power_off(self) -> None: ...
    def brake_release(self) -> None: ...
    def unlock_protective_stop(self) -> None: ...
    def restart_safety(self) -> None: ...


# --- dashboard and script ports -----------------------------------------------------------


class ProgramControl(ProgramState, Protocol):
    """The dashboard's program commands: ``play``, ``pause``, ``stop``."""

    def play(self) -> bool: ...
    def pause(self) -> bool: ...
    def stop_program(self, why: str) -> bool: ...


class DashboardTarget(Protocol):
    """What the dashboard server reads and commands (29999, spec §4)."""

    remote_control: bool
    version_text: str
    build_date: str

    @property
    def version(self) -> tuple[int, int, int, int]: ...
    @property
    def model(self) -> RobotModel: ...

    @property
    def safety(self) -> SafetyPanel: ...
    @property
    def programs(self) -> ProgramControl: ...


class MessageSource(Protocol):
    """What primary and secondary send unasked: VERSION on connect, ROBOT_STATE at 10 Hz."""

    def version_message(self) -> bytes: ...
    def robot_state_message(self) -> bytes: ...


class ScriptSink(Protocol):
    """Where a script received on 30001–30003 goes."""

    def submit_script(self, text: str, port: str) -> None: ...


# --- fault hooks ------------------------------------------------------------------------


class Server(Protocol):
    """One of the five servers: started and stopped with the controller, and the state its
    fault hooks set (send nothing until ``stalled_until``; ``corrupt`` the next package)."""

    stalled_until: float
    corrupt: bool

    async def start(self, host: str, port: int) -> int: ...
    async def stop(self) -> None: ...
    def drop(self) -> None: ...  # abort every client connection


class FaultTarget(Clocked, Protocol):
    """What the fault hooks reach: the servers by name, the safety events, the pendant's
    speed slider and its Remote / Local control switch."""

    speed_fraction: float
    remote_control: bool

    @property
    def safety(self) -> SafetyStops: ...
    def server_for(self, name: str) -> Server: ...
