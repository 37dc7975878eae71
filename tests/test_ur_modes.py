"""The driver's mode tables hold UR's numbering (spec §2.2–2.4); unknown values have no name."""

from __future__ import annotations

import pytest

from sdi_hw.drivers.ur.dashboard import ROBOT_MODES
from sdi_hw.drivers.ur.modes import (
    EMERGENCY_STOPS,
    MAY_MOVE,
    RobotMode,
    RuntimeState,
    SafetyMode,
    SafetyStatus,
    name_of,
)
from sdi_hw.drivers.ur.rtde.state import RTDEState


def test_values_as_ur_documents_them() -> None:
    assert RobotMode.NO_CONTROLLER == -1 and RobotMode.RUNNING == 7
    assert RobotMode.UPDATING_FIRMWARE == 8 and len(RobotMode) == 10
    assert SafetyMode.NORMAL == 1 and SafetyMode.PROTECTIVE_STOP == 3
    assert SafetyMode.SYSTEM_THREE_POSITION_ENABLING_STOP == 13 and len(SafetyMode) == 13
    assert SafetyStatus is SafetyMode
    assert [s.name for s in RuntimeState] == [
        "STOPPING",
        "STOPPED",
        "PLAYING",
        "PAUSING",
        "PAUSED",
        "RESUMING",
    ]
    assert RuntimeState.PLAYING == 2
    assert MAY_MOVE == {1, 2} and EMERGENCY_STOPS == {6, 7}
    assert ROBOT_MODES[0] == "NO_CONTROLLER" and ROBOT_MODES[-1] == "UPDATING_FIRMWARE"


def test_name_of_unknown_values() -> None:
    assert name_of(SafetyMode, 3) == "PROTECTIVE_STOP"
    assert name_of(SafetyMode, 22) == "UNKNOWN"  # newer controllers extend the table
    assert name_of(RuntimeState, 9, "?") == "?"


def test_rtde_state_typed_accessors() -> None:
    s = RTDEState({"timestamp": 1.5, "robot_mode": 7, "actual_q": (0.0,) * 6}, 0.0)
    assert s.timestamp == 1.5 and s.integer("robot_mode") == 7
    assert s.vector("actual_q") == (0.0,) * 6
    with pytest.raises(TypeError):
        s.integer("actual_q")
    with pytest.raises(TypeError):
        s.vector("robot_mode")
