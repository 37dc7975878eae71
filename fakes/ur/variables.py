"""The real controller's RTDE variable names and their types.

Taken once from UR's RTDE guide tables as URCL's exhaustive type table
(``src/rtde/data_package.cpp``) lists them. Outputs are readable by any number of connections;
inputs are owned by one connection at a time. Names only present on newer software are listed
in :data:`E_SERIES_ONLY` and answered ``NOT_FOUND`` by a 3.x controller.
"""

from __future__ import annotations

V6 = "VECTOR6D"
V3 = "VECTOR3D"


def _outputs() -> dict[str, str]:
    out: dict[str, str] = {
        "timestamp": "DOUBLE",
        "target_q": V6,
        "target_qd": V6,
        "target_qdd": V6,
        "target_current": V6,
        "target_moment": V6,
        "actual_q": V6,
        "actual_qd": V6,
        "actual_current": V6,
        "actual_current_window": V6,
        "joint_control_output": V6,
        "actual_TCP_pose": V6,
        "actual_TCP_speed": V6,
        "actual_TCP_force": V6,
        "target_TCP_pose": V6,
        "target_TCP_speed": V6,
        "actual_digital_input_bits": "UINT64",
        "joint_temperatures": V6,
        "actual_execution_time": "DOUBLE",
        "robot_mode": "INT32",
        "joint_mode": "VECTOR6INT32",
        "safety_mode": "INT32",
        "safety_status": "INT32",
        "actual_tool_accelerometer": V3,
        "speed_scaling": "DOUBLE",
        "target_speed_fraction": "DOUBLE",
        "actual_momentum": "DOUBLE",
        "actual_main_voltage": "DOUBLE",
        "actual_robot_voltage": "DOUBLE",
        "actual_robot_current": "DOUBLE",
        "actual_joint_voltage": V6,
        "actual_digital_output_bits": "UINT64",
        "runtime_state": "UINT32",
        "elbow_position": V3,
        "elbow_velocity": V3,
        "robot_status_bits": "UINT32",
        "safety_status_bits": "UINT32",
        "analog_io_types": "UINT32",
        "standard_analog_input0": "DOUBLE",
        "standard_analog_input1": "DOUBLE",
        "standard_analog_output0": "DOUBLE",
        "standard_analog_output1": "DOUBLE",
        "io_current": "DOUBLE",
        "euromap67_input_bits": "UINT32",
        "euromap67_output_bits": "UINT32",
        "euromap67_24V_voltage": "DOUBLE",
        "euromap67_24V_current": "DOUBLE",
        "tool_mode": "UINT32",
        "tool_analog_input_types": "UINT32",
        "tool_analog_input0": "DOUBLE",
        "tool_analog_input1": "DOUBLE",
        "tool_output_voltage": "INT32",
        "tool_output_current": "DOUBLE",
        "tool_temperature": "DOUBLE",
        "tcp_force_scalar": "DOUBLE",
        "output_bit_registers0_to_31": "UINT32",
        "output_bit_registers32_to_63": "UINT32",
        "payload": "DOUBLE",
        "payload_cog": V3,
        "payload_inertia": V6,
        "script_control_line": "UINT32",
        "ft_raw_wrench": V6,
        "joint_position_deviation_ratio": "DOUBLE",
        "collision_detection_ratio": "DOUBLE",
        "time_scale_source": "INT32",
        "tcp_offset": V6,
    }
    for n in range(64, 128):
        out[f"output_bit_register_{n}"] = "BOOL"
    for n in range(48):
        out[f"output_int_register_{n}"] = "INT32"
    for n in range(48):
        out[f"output_double_register_{n}"] = "DOUBLE"
    return out


def _inputs() -> dict[str, str]:
    inp: dict[str, str] = {
        "speed_slider_mask": "UINT32",
        "speed_slider_fraction": "DOUBLE",
        "standard_digital_output_mask": "UINT8",
        "standard_digital_output": "UINT8",
        "configurable_digital_output_mask": "UINT8",
        "configurable_digital_output": "UINT8",
        "tool_digital_output_mask": "UINT8",
        "tool_digital_output": "UINT8",
        "standard_analog_output_mask": "UINT8",
        "standard_analog_output_type": "UINT8",
        "standard_analog_output_0": "DOUBLE",
        "standard_analog_output_1": "DOUBLE",
        "input_bit_registers0_to_31": "UINT32",
        "input_bit_registers32_to_63": "UINT32",
        "external_force_torque": V6,
    }
    for n in range(64, 128):
        inp[f"input_bit_register_{n}"] = "BOOL"
    for n in range(48):
        inp[f"input_int_register_{n}"] = "INT32"
    for n in range(48):
        inp[f"input_double_register_{n}"] = "DOUBLE"
    return inp


OUTPUTS: dict[str, str] = _outputs()
INPUTS: dict[str, str] = _inputs()

#: Names a 3.x (CB3) controller does not know.
E_SERIES_ONLY: frozenset[str] = frozenset(
    {
        "ft_raw_wrench",
        "external_force_torque",
        "joint_position_deviation_ratio",
        "collision_detection_ratio",
        "time_scale_source",
        "tcp_offset",
        "script_control_line",
    }
)

NOT_FOUND = "NOT_FOUND"
IN_USE = "IN_USE"


def output_type(name: str, major: int) -> str:
    """The type string the controller answers for an output name (``NOT_FOUND`` if unknown)."""
    if major < 5 and name in E_SERIES_ONLY:
        return NOT_FOUND
    return OUTPUTS.get(name, NOT_FOUND)


def input_type(name: str, major: int) -> str:
    """The type string for an input name (``NOT_FOUND`` if unknown)."""
    if major < 5 and name in E_SERIES_ONLY:
        return NOT_FOUND
    return INPUTS.get(name, NOT_FOUND)
