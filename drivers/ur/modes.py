"""The controller's mode tables, as UR numbers them (spec §2.2–2.4), for the driver side.

RTDE reports ``robot_mode``, ``safety_mode`` / ``safety_status`` and ``runtime_state`` as
integers; the dashboard answers with the same names. Values a newer controller may add are not
members: look them up with ``name_of`` (which answers a default) and treat an unknown safety
mode as "not normal".
"""

from __future__ import annotations

import enum


class RobotMode(enum.IntEnum):
    """``robot_mode`` (RTDE INT32; the dashboard's ``robotmode`` names)."""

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


class SafetyMode(enum.IntEnum):
    """``safety_mode`` and ``safety_status`` (one numbering; RTDE INT32)."""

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


#: ``safety_status`` (3.10 / 5.4+) uses the numbering of ``safety_mode``.
SafetyStatus = SafetyMode


class RuntimeState(enum.IntEnum):
    """``runtime_state`` (RTDE UINT32): the program's state; running is exactly PLAYING."""

    STOPPING = 0
    STOPPED = 1
    PLAYING = 2
    PAUSING = 3
    PAUSED = 4
    RESUMING = 5


#: Safety modes in which the arm may move.
MAY_MOVE: frozenset[int] = frozenset({SafetyMode.NORMAL, SafetyMode.REDUCED})
#: The emergency stops (a person must release them; not recovered by the driver).
EMERGENCY_STOPS: frozenset[int] = frozenset(
    {SafetyMode.SYSTEM_EMERGENCY_STOP, SafetyMode.ROBOT_EMERGENCY_STOP}
)


def name_of(table: type[enum.IntEnum], value: int, unknown: str = "UNKNOWN") -> str:
    """The member name of ``value`` in ``table``, or ``unknown`` for a value it lacks."""
    try:
        return table(value).name
    except ValueError:
        return unknown
