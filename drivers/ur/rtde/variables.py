"""RTDE variable names the driver uses, with the types the real controller gives them (spec §2).

Used to check a SETUP reply: a type that differs from this table means a controller version
we were not written for (``VersionMismatch``), not something to decode blindly.
"""

from __future__ import annotations

import re

OUTPUT_TYPES: dict[str, str] = {
    "timestamp": "DOUBLE",
    "actual_q": "VECTOR6D",
    "actual_qd": "VECTOR6D",
    "target_q": "VECTOR6D",
    "target_qd": "VECTOR6D",
    "target_qdd": "VECTOR6D",
    "actual_TCP_pose": "VECTOR6D",
    "actual_TCP_speed": "VECTOR6D",
    "actual_TCP_force": "VECTOR6D",
    "target_TCP_pose": "VECTOR6D",
    "target_TCP_speed": "VECTOR6D",
    "ft_raw_wrench": "VECTOR6D",
    "robot_mode": "INT32",
    "joint_mode": "VECTOR6INT32",
    "safety_mode": "INT32",
    "safety_status": "INT32",
    "runtime_state": "UINT32",
    "speed_scaling": "DOUBLE",
    "target_speed_fraction": "DOUBLE",
    "robot_status_bits": "UINT32",
    "safety_status_bits": "UINT32",
    "actual_digital_input_bits": "UINT64",
    "actual_digital_output_bits": "UINT64",
    "actual_tool_accelerometer": "VECTOR3D",
    "payload": "DOUBLE",
    "payload_cog": "VECTOR3D",
    "actual_execution_time": "DOUBLE",
    "speed_slider_mask": "UINT32",
    "speed_slider_fraction": "DOUBLE",
}

_REGISTER = re.compile(r"^(input|output)_(int|double|bit)_register_(\d+)$")
_REGISTER_TYPES = {"int": "INT32", "double": "DOUBLE", "bit": "BOOL"}


def expected_type(name: str) -> str | None:
    """The controller's type for ``name``, or None when this table does not know it."""
    if name in OUTPUT_TYPES:
        return OUTPUT_TYPES[name]
    m = _REGISTER.fullmatch(name)
    if m:
        return _REGISTER_TYPES[m.group(2)]
    return None


def int_in(n: int) -> str:
    return f"input_int_register_{n}"


def double_in(n: int) -> str:
    return f"input_double_register_{n}"


def int_out(n: int) -> str:
    return f"output_int_register_{n}"


def double_out(n: int) -> str:
    return f"output_double_register_{n}"
