"""The arm's state as the driver reads it: the RTDE output recipe and its decoded form.

``STATE_OUTPUTS`` is the one output recipe the arm subscribes to (motion state, modes, the
control program's mailbox outputs); ``ArmState`` is one package of it as numpy arrays and ints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sdi_hw.drivers.ur import mailbox as mb
from sdi_hw.drivers.ur.rtde.state import RTDEState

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
            timestamp=s.timestamp,
            received_at=s.received_at,
            tcp_pose=np.array(v["actual_TCP_pose"]),
            tcp_speed=np.array(v["actual_TCP_speed"]),
            tcp_force=np.array(v["actual_TCP_force"]),
            joints=np.array(v["actual_q"]),
            joint_speeds=np.array(v["actual_qd"]),
            robot_mode=s.integer("robot_mode"),
            safety_mode=s.integer("safety_mode"),
            runtime_state=s.integer("runtime_state"),
            speed_scaling=s.number("speed_scaling"),
        )
