"""The RTDE output table: for each output name, a getter of its live value.

A recipe resolves its names to getters once, at setup; each published cycle calls them. The
getters close over the objects that hold the values (the controller, its safety state, the
program runner, the register bank) and read their attributes directly: one closure call per
value, no lookup.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from sdi_hw.fakes.ur.modes import POWERED, JointMode, RobotMode, RuntimeState, safety_status_bits
from sdi_hw.fakes.ur.ports import ModeState, ProgramState, RegisterFile, RobotState
from sdi_hw.fakes.ur.variables import OUTPUTS

Getter = Callable[[], Any]

# Bound once: looking a member up on its Enum class costs ~0.2 µs on 3.11, and these getters
# run every published cycle.
_RUNNING = RobotMode.RUNNING
_PLAYING = RuntimeState.PLAYING
_JOINT_RUNNING = JointMode.RUNNING
_JOINT_OFF = JointMode.SHUTTING_DOWN


def _zero(rtde_type: str) -> Any:
    """The value of an output the fake does not model (zeros of its RTDE type)."""
    if rtde_type == "VECTOR6D":
        return [0.0] * 6
    if rtde_type.startswith("VECTOR6"):
        return [0] * 6
    if rtde_type == "VECTOR3D":
        return [0.0] * 3
    if rtde_type == "DOUBLE":
        return 0.0
    if rtde_type == "BOOL":
        return False
    return 0


def _element(arr: list[Any], idx: int) -> Getter:
    return lambda: arr[idx]


class OutputTable:
    """Output name → getter, over the arm, the modes, the program and the registers."""

    def __init__(
        self, c: RobotState, modes: ModeState, programs: ProgramState, registers: RegisterFile
    ) -> None:
        self.registers = registers
        self._getters = _named_getters(c, modes, programs, registers)

    def getter(self, name: str) -> Getter:
        """The getter of a known output name (see :mod:`sdi_hw.fakes.ur.variables`)."""
        g = self._getters.get(name)
        if g is not None:
            return g
        regs = self.registers
        for prefix, arr in (
            ("output_int_register_", regs.out_int),
            ("output_double_register_", regs.out_double),
            ("output_bit_register_", regs.out_bool),
        ):
            if name.startswith(prefix):
                return _element(arr, int(name[len(prefix) :]))
        zero = _zero(OUTPUTS[name])
        return lambda: zero


def _named_getters(
    c: RobotState, modes: ModeState, programs: ProgramState, regs: RegisterFile
) -> dict[str, Getter]:
    out_bool = regs.out_bool

    def bits(lo: int) -> Callable[[], int]:
        return lambda: sum(1 << i for i in range(32) if out_bool[lo + i])

    def robot_status() -> int:
        b = 1 if modes.robot_mode in POWERED else 0
        return b | (2 if programs.runtime_state == _PLAYING else 0)

    return {
        "timestamp": lambda: c.timestamp,
        "target_q": lambda: c.q,
        "target_qd": lambda: c.qd,
        "target_qdd": lambda: c.qdd,
        "actual_q": lambda: c.q,
        "actual_qd": lambda: c.qd,
        "actual_TCP_pose": lambda: c.tcp_pose,
        "actual_TCP_speed": lambda: c.tcp_twist,
        "actual_TCP_force": lambda: c.tcp_force,
        "target_TCP_pose": lambda: c.tcp_pose,
        "target_TCP_speed": lambda: c.tcp_twist,
        "ft_raw_wrench": lambda: c.raw_wrench,
        "robot_mode": lambda: modes.robot_mode,
        "joint_mode": lambda: [_JOINT_RUNNING if modes.robot_mode == _RUNNING else _JOINT_OFF] * 6,
        "safety_mode": lambda: modes.safety_mode,
        "safety_status": lambda: modes.safety_mode,
        "runtime_state": lambda: programs.runtime_state,
        "speed_scaling": lambda: c.speed_fraction,
        "target_speed_fraction": lambda: c.speed_fraction,
        "robot_status_bits": robot_status,
        "safety_status_bits": lambda: safety_status_bits(modes.safety_mode),
        "actual_digital_output_bits": lambda: c.digital_out,
        "payload": lambda: c.payload_kg,
        "payload_cog": lambda: c.payload_cog,
        "tcp_offset": lambda: c.tcp_offset,
        "joint_temperatures": lambda: [30.0] * 6,
        "actual_main_voltage": lambda: 48.0,
        "actual_robot_voltage": lambda: 48.0,
        "actual_joint_voltage": lambda: [48.0] * 6,
        "actual_execution_time": lambda: 0.3,
        "output_bit_registers0_to_31": bits(0),
        "output_bit_registers32_to_63": bits(32),
    }
