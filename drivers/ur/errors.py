"""Typed errors of the UR driver, grouped by who is at fault.

- the link (``LinkLost``): TCP closed, reset or silent too long;
- the peer (``ProtocolError``): bytes that do not follow the protocol;
- the versions (``VersionMismatch``): the controller refuses or lacks what we need;
- the arm (``UnsupportedModel``, ``ModelMismatch``): one the driver has no kinematics for, or
  not the one the cell file names;
- the controller (``ControllerRefused``, ``ControllerFault``): it understood and said no, or the
  arm stopped (protective stop, e-stop, script exception, watchdog);
- the caller (``IllegalRequest``): a command outside the configured limits, refused before
  anything is sent; ``CommandPreempted``: the caller's own later command replaced it;
- the clock (``CommandTimeout``, a ``TimeoutError``): not acknowledged or finished in time.

A guarded move that never trips raises the core's ``sdi_hw.errors.GuardNotTripped``.
"""

from __future__ import annotations

from sdi_hw.errors import SdiError


class URError(SdiError):
    """Root of every error the UR driver raises."""


class LinkLost(URError, ConnectionError):
    """The TCP connection to the controller closed, failed or went silent."""


class ProtocolError(URError):
    """The controller sent bytes that do not follow the protocol (malformed package)."""


class VersionMismatch(URError):
    """The controller does not speak the protocol version or lacks a feature we need."""


class UnsupportedModel(URError):
    """The controller reports an arm the driver has no kinematics for (or names none)."""


class ModelMismatch(URError):
    """The controller's arm is not the model the cell file names (``[ur] model``)."""


class ControllerRefused(URError):
    """The controller understood a request and refused it (its own words in the message)."""


class ScriptRefused(ControllerRefused):
    """The controller would not run our script (C210: not in Remote Control mode)."""


class VariableNotFound(ControllerRefused):
    """An RTDE recipe named a variable the controller does not know (``NOT_FOUND``)."""

    def __init__(self, names: list[str]) -> None:
        super().__init__(f"RTDE variables not found on the controller: {', '.join(names)}")
        self.names = names


class InputInUse(ControllerRefused):
    """An RTDE input is owned by another connection or a fieldbus (``IN_USE``)."""

    def __init__(self, names: list[str]) -> None:
        super().__init__(
            f"RTDE inputs already in use by another client or fieldbus: {', '.join(names)}"
        )
        self.names = names


class ControllerFault(URError):
    """The arm or its program stopped: protective stop, e-stop, script error, watchdog."""


class ProtectiveStop(ControllerFault):
    """The controller is in a protective stop (safety mode 3); ``reason``: what the controller
    said of it (its ERROR_CODE), when that had come."""

    def __init__(self, message: str = "the arm is in a protective stop", reason: str = "") -> None:
        super().__init__(f"{message} ({reason})" if reason else message)
        self.reason = reason


class EmergencyStop(ControllerFault):
    """The controller is emergency-stopped (system or robot e-stop)."""


class ScriptError(ControllerFault):
    """A URScript compile or runtime error reported on the primary interface."""

    def __init__(self, text: str, line: int = 0, column: int = 0) -> None:
        super().__init__(f"URScript error at line {line}, column {column}: {text}")
        self.text, self.line, self.column = text, line, column


class ProgramStopped(ControllerFault):
    """The control program is not running (``runtime_state`` is not PLAYING)."""


class WatchdogTripped(ControllerFault):
    """The control program's heartbeat watchdog stopped the arm."""


class CommandPreempted(URError):
    """A later command replaced this one before it finished (e.g. ``stop()`` during a move)."""


class CommandTimeout(URError, TimeoutError):
    """A command was not acknowledged or finished within its timeout."""


class IllegalRequest(URError, ValueError):
    """A command outside the configured limits or a malformed argument, refused before sending."""
