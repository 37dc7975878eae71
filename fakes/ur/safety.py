"""Safety modes and the protective-stop rule on the world's wrist force."""

from __future__ import annotations

import numpy as np

NORMAL = 1
PROTECTIVE_STOP = 3
ROBOT_EMERGENCY_STOP = 7

# robot modes
POWER_OFF, IDLE, RUNNING = 3, 5, 7
# runtime states
STOPPED, PLAYING, PAUSED = 1, 2, 4

#: Deceleration of a protective stop (category 2) and of an e-stop (category 1), rad/s².
PSTOP_DECEL_RAD_S2 = 8.0
ESTOP_DECEL_RAD_S2 = 20.0
#: Deceleration when a program stops while the arm moves, rad/s².
PROGRAM_STOP_DECEL_RAD_S2 = 4.0
#: Protective-stop error code the controller reports (C153: "force limit" class of stops).
PSTOP_CODE = 153

G = 9.81


def tcp_force_base(wrench_sensor: np.ndarray, r_base_flange: np.ndarray, payload_kg: float):
    """The sensor wrench rotated into the base frame with the payload's weight removed."""
    f = r_base_flange @ wrench_sensor[:3]
    m = r_base_flange @ wrench_sensor[3:]
    f = f - np.array([0.0, 0.0, -payload_kg * G])
    return np.concatenate([f, m])


def safety_status_bits(safety_mode: int) -> int:
    """``safety_status_bits`` for a safety mode (spec §2.5)."""
    bits = {
        NORMAL: 1 << 0,
        2: 1 << 1,
        PROTECTIVE_STOP: 1 << 2,
        4: 1 << 3,
        5: 1 << 4,
        6: (1 << 5) | (1 << 7),
        ROBOT_EMERGENCY_STOP: (1 << 6) | (1 << 7),
        8: 1 << 8,
        9: 1 << 9,
    }.get(safety_mode, 0)
    if safety_mode not in (NORMAL, 2):
        bits |= 1 << 10
    return bits
