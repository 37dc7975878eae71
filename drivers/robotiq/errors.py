"""Typed errors of the Robotiq drivers: link, protocol, and every 2F fault code.

Each gripper fault code (gFLT, spec §2.4) has its own class carrying the manual's meaning,
its class (priority, minor, major) and how it clears, so callers can catch exactly the one
they can handle (``except GripperOverTemperature``) or a whole family (``GripperMajorFault``).

As everywhere in the project, a lost or unopenable link is a ``ConnectionError``
(:class:`RobotiqLinkError` and below) and every timeout a ``TimeoutError``
(:class:`RobotiqTimeout` and below, and :class:`FTStaleData`, a silence timeout). Both are
``OSError`` subclasses: an ``except OSError`` around a driver call catches them too.
"""

from __future__ import annotations

from sdi_hw.errors import SdiError


class RobotiqError(SdiError):
    """Root of every error raised by the Robotiq drivers."""


# --- link and protocol ------------------------------------------------------------------
class RobotiqLinkError(RobotiqError, ConnectionError):
    """The serial link is down, could not be opened, or did not come back in time."""


class RobotiqNoResponse(RobotiqLinkError):
    """The device did not answer (wrong id, bad CRC on either side, or nobody there)."""


class RobotiqProtocolError(RobotiqError):
    """The device answered with a Modbus exception or a reply that does not fit the request."""


class ModbusReplyError(RobotiqProtocolError, ValueError):
    """A reply that is not the expected one (exception code, bad CRC, wrong shape): raised by
    the pure FT 300 codec, which knows the frame but not the register the driver asked for."""


class RobotiqTimeout(RobotiqError, TimeoutError):
    """A device action (activation, move, stream start) did not finish in time."""


class GripperActivationTimeout(RobotiqTimeout):
    """Activation did not report "complete" (gSTA = 3) in time."""


class GripperMoveTimeout(RobotiqTimeout):
    """A move neither reached its target nor detected an object in time."""


class GripperCommandError(RobotiqError, ValueError):
    """A move argument is outside what the gripper model can do."""


# --- gripper faults (gFLT) ----------------------------------------------------------------
class GripperFault(RobotiqError):
    """The gripper reports a fault code (gFLT ≠ 0)."""

    code: int = -1
    kind: str = "unknown"  # priority, minor or major
    meaning: str = "unknown fault code"
    clears: str = "unknown"

    def __init__(self, code: int | None = None, detail: str = "") -> None:
        if code is not None:
            self.code = code
        msg = (
            f"gripper fault 0x{self.code:02X} ({self.kind}): {self.meaning}; clears: {self.clears}"
        )
        super().__init__(msg + (f" [{detail}]" if detail else ""))


class GripperPriorityFault(GripperFault):
    kind = "priority"


class GripperMinorFault(GripperFault):
    kind = "minor"


class GripperMajorFault(GripperFault):
    """Latched until a reset (rACT 1 → 0 → 1): see ``Gripper.clear_fault``."""

    kind = "major"


class GripperActionDelayed(GripperPriorityFault):
    code, meaning = 0x05, "action delayed: activation or re-activation must finish first"
    clears = "on its own once activation completes"


class GripperActivationRequired(GripperPriorityFault):
    code, meaning = 0x07, "the activation bit (rACT) must be set before any action"
    clears = "set rACT (activate)"


class GripperOverTemperature(GripperMinorFault):
    code, meaning = 0x08, "maximum operating temperature exceeded (>= 85 C); wait below 80 C"
    clears = "on its own once cooled"


class GripperNoCommunication(GripperMinorFault):
    code, meaning = 0x09, "no communication for at least 1 second"
    clears = "on its own when traffic resumes"


class GripperUnderVoltage(GripperMajorFault):
    code, meaning = 0x0A, "supply below the minimum operating voltage"
    clears = "reset (rACT 1 -> 0 -> 1)"


class GripperAutoReleaseInProgress(GripperMajorFault):
    code, meaning = 0x0B, "automatic release in progress"
    clears = "reset (rACT 1 -> 0 -> 1)"


class GripperInternalFault(GripperMajorFault):
    code, meaning = 0x0C, "internal fault; contact Robotiq support"
    clears = "reset (rACT 1 -> 0 -> 1)"


class GripperActivationFault(GripperMajorFault):
    code, meaning = 0x0D, "activation fault: something got in the way of the activation"
    clears = "reset (rACT 1 -> 0 -> 1)"


class GripperOvercurrent(GripperMajorFault):
    code, meaning = 0x0E, "overcurrent triggered"
    clears = "reset (rACT 1 -> 0 -> 1)"


class GripperAutoReleaseDone(GripperMajorFault):
    code, meaning = 0x0F, "automatic release completed"
    clears = "reset (rACT 1 -> 0 -> 1)"


class GripperControllerFault(GripperFault):
    """kFLT ≠ 0: a fault of the optional Universal Controller (spec §2.4)."""

    kind = "controller"


FAULT_CLASSES: dict[int, type[GripperFault]] = {
    cls.code: cls
    for cls in (
        GripperActionDelayed,
        GripperActivationRequired,
        GripperOverTemperature,
        GripperNoCommunication,
        GripperUnderVoltage,
        GripperAutoReleaseInProgress,
        GripperInternalFault,
        GripperActivationFault,
        GripperOvercurrent,
        GripperAutoReleaseDone,
    )
}

CONTROLLER_FAULTS: dict[int, str] = {
    0x4: "24 V not detected (USB reconfiguration still possible)",
    0x5: "no device found on the bus",
    0x9: "main protocol still booting",
    0xC: "emergency stop engaged",
    0xE: "controller overcurrent protection tripped",
}


def gripper_fault(code: int) -> GripperFault:
    """The typed error for a gFLT code (an unlisted non-zero code gives a plain GripperFault)."""
    cls = FAULT_CLASSES.get(code)
    return cls() if cls is not None else GripperFault(code)


def controller_fault(code: int) -> GripperControllerFault:
    """The typed error for a kFLT code."""
    err = GripperControllerFault(code)
    err.meaning = CONTROLLER_FAULTS.get(code, "unknown controller fault")
    err.args = (f"controller fault 0x{code:X}: {err.meaning}",)
    return err


# --- FT 300 -----------------------------------------------------------------------------
class FTError(RobotiqError):
    """Root of the FT 300 driver's errors."""


class FTStaleData(FTError, TimeoutError):
    """No valid stream frame arrived within the stale-data limit."""


class FTLinkLost(FTError, RobotiqLinkError):
    """The sensor's serial port went away while streaming."""


class FTNotStreaming(FTError):
    """A stream operation was asked for while the sensor is not streaming."""


class FTStreamLost(FTError, RobotiqLinkError):
    """The wrench stream is gone for good: silent past the executive's health bound, or its
    port lost or the stream stopped (``sdi_hw.executive.health``)."""
