"""The controller's mode tables as the fake reports them (spec §2.2–2.5), one place for all.

The RTDE outputs, the dashboard replies and the primary interface's ROBOT_STATE all read
these. Members are ``IntEnum``s, so they go on the wire and compare as the plain numbers.
"""

from __future__ import annotations

from enum import IntEnum


class RobotMode(IntEnum):
    """``robot_mode`` (RTDE INT32) and the dashboard's ``robotmode`` names (spec §2.2)."""

    NO_CONTROLLER = -1
    DISCONNECTED = 0
    CONFIRM_SAFETY = 1
    BOOTING = 2
    POWER_OFF = 3
    POWER_ON = 4
    IDLE = 5  # powered, brakes engaged
    BACKDRIVE = 6
    RUNNING = 7  # brakes released
    UPDATING_FIRMWARE = 8


class SafetyMode(IntEnum):
    """``safety_mode`` / ``safety_status`` (RTDE INT32) and the dashboard names (spec §2.3)."""

    NORMAL = 1
    REDUCED = 2
    PROTECTIVE_STOP = 3
    RECOVERY = 4
    SAFEGUARD_STOP = 5
    SYSTEM_EMERGENCY_STOP = 6
    ROBOT_EMERGENCY_STOP = 7
    VIOLATION = 8
    FAULT = 9
    VALIDATE_JOINT_ID = 10
    UNDEFINED_SAFETY_MODE = 11
    AUTOMATIC_MODE_SAFEGUARD_STOP = 12
    SYSTEM_THREE_POSITION_ENABLING_STOP = 13


class RuntimeState(IntEnum):
    """``runtime_state`` (RTDE UINT32, spec §2.4); "program running" is exactly PLAYING."""

    STOPPING = 0
    STOPPED = 1
    PLAYING = 2
    PAUSING = 3
    PAUSED = 4
    RESUMING = 5


class JointMode(IntEnum):
    """The per-joint ``joint_mode`` values the fake reports (UR's joint-mode list; the spec
    only records 253 while running)."""

    SHUTTING_DOWN = 236
    RUNNING = 253


#: Robot modes in which the arm is powered (``robot_status_bits`` bit 0, ROBOT_STATE power_on).
POWERED = frozenset({RobotMode.POWER_ON, RobotMode.IDLE, RobotMode.RUNNING})
#: Safety modes in which the arm may move.
MOTION_ALLOWED = frozenset({SafetyMode.NORMAL, SafetyMode.REDUCED})
#: Safety modes that count as emergency-stopped (ROBOT_STATE ``estopped``).
EMERGENCY_STOPPED = frozenset({SafetyMode.SYSTEM_EMERGENCY_STOP, SafetyMode.ROBOT_EMERGENCY_STOP})

#: ``safety_status_bits`` per safety mode (spec §2.5); bit 10 "stopped due to safety" is added
#: for every mode outside :data:`MOTION_ALLOWED`.
_SAFETY_STATUS_BITS: dict[int, int] = {
    SafetyMode.NORMAL: 1 << 0,
    SafetyMode.REDUCED: 1 << 1,
    SafetyMode.PROTECTIVE_STOP: 1 << 2,
    SafetyMode.RECOVERY: 1 << 3,
    SafetyMode.SAFEGUARD_STOP: 1 << 4,
    SafetyMode.SYSTEM_EMERGENCY_STOP: (1 << 5) | (1 << 7),
    SafetyMode.ROBOT_EMERGENCY_STOP: (1 << 6) | (1 << 7),
    SafetyMode.VIOLATION: 1 << 8,
    SafetyMode.FAULT: 1 << 9,
}


def safety_status_bits(safety_mode: int) -> int:
    """``safety_status_bits`` for a safety mode (spec §2.5)."""
    bits = _SAFETY_STATUS_BITS.get(safety_mode, 0)
    if safety_mode not in MOTION_ALLOWED:
        bits |= 1 << 10
    return bits


def mode_name(table: type[IntEnum], value: int, unknown: str) -> str:
    """The name of ``value`` in ``table`` as the dashboard prints it, ``unknown`` if none."""
    try:
        return table(value).name
    except ValueError:
        return unknown
