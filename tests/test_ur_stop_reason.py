"""A protective stop's error names what the controller said of it: the ERROR_CODE message on
the secondary interface (code, argument, text), kept from a warning up, forgotten once the arm
runs normally again (``drivers/ur/safety.py``; over the wire: ``test_ur_arm_fake.py``)."""

from __future__ import annotations

import asyncio

import pytest

from sdi_hw.drivers.ur import mailbox as mb
from sdi_hw.drivers.ur import safety
from sdi_hw.drivers.ur.errors import ProtectiveStop
from sdi_hw.drivers.ur.modes import RuntimeState, SafetyMode
from sdi_hw.drivers.ur.primary import RM_ERROR_CODE, ErrorCodeMessage, RobotMessage
from sdi_hw.drivers.ur.rtde.state import RTDEState
from sdi_hw.drivers.ur.safety import SafetyMonitor


def _state(mode: int) -> RTDEState:
    values = {
        "safety_mode": mode,
        "runtime_state": int(RuntimeState.PLAYING),
        mb.SESSION: 7,
    }
    return RTDEState(values, 0.0)


def _error(code: int, level: int, text: str) -> RobotMessage:
    return RobotMessage(0, 0, RM_ERROR_CODE, ErrorCodeMessage(code, 0, level, text))


def test_the_stop_names_the_controllers_reason() -> None:
    m = SafetyMonitor()
    m.on_state(_state(SafetyMode.NORMAL))
    m.on_robot_message(_error(999, 1, "an info message"))  # below a warning: not a reason
    assert m.stop_reason == ""
    m.on_robot_message(_error(153, 2, "Protective stop: force limit"))
    m.on_state(_state(SafetyMode.PROTECTIVE_STOP))
    fault = m.fault(_state(SafetyMode.PROTECTIVE_STOP), 7)
    assert isinstance(fault, ProtectiveStop)
    assert str(fault) == "the arm is in a protective stop (C153A0: Protective stop: force limit)"
    m.on_state(_state(SafetyMode.NORMAL))  # recovered: the next stop says its own reason
    assert m.stop_reason == ""
    assert m.fault(_state(SafetyMode.NORMAL), 7) is None


async def test_a_stop_seen_before_its_reason_waits_for_it_briefly() -> None:
    m = SafetyMonitor()
    early = m.fault(_state(SafetyMode.PROTECTIVE_STOP), 7)
    assert isinstance(early, ProtectiveStop) and early.reason == ""

    async def report() -> None:
        await asyncio.sleep(0)  # the secondary interface's message, a moment after RTDE
        m.on_robot_message(_error(153, 2, "Protective stop: force limit"))

    task = asyncio.create_task(report())
    late = await m.explained(early)
    await task
    assert str(late) == "the arm is in a protective stop (C153A0: Protective stop: force limit)"
    # No reason at all: the stop as it was, after the short wait (the arm stops regardless).
    assert await SafetyMonitor().explained(early) is early


def test_a_report_from_long_before_the_stop_is_not_its_reason(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    m = SafetyMonitor()
    m.on_state(_state(SafetyMode.NORMAL))
    m.on_robot_message(_error(210, 2, "script refused"))  # an earlier warning, kept...
    monkeypatch.setattr(safety, "REASON_FRESH_S", -1.0)  # ... and by now too old
    m.on_state(_state(SafetyMode.PROTECTIVE_STOP))
    assert m.stop_reason == ""
    assert str(m.fault(_state(SafetyMode.PROTECTIVE_STOP), 7)) == "the arm is in a protective stop"


@pytest.mark.parametrize("level", [2 + 128, 4])  # a DEVL_ warning, a fault
def test_a_report_from_a_warning_up_is_a_reason(level: int) -> None:
    m = SafetyMonitor()
    m.on_robot_message(_error(157, level, ""))
    assert m.stop_reason == "C157A0"
    assert "(C157A0)" in str(m.fault(_state(SafetyMode.PROTECTIVE_STOP), 7))
