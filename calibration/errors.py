"""The calibration procedures' errors."""

from __future__ import annotations

from sdi_hw.errors import SdiError


class CalibrationError(SdiError):
    """Root of the calibration procedures' errors."""


class CalibrationRefused(CalibrationError):
    """The data cannot determine the result (too little spread, too few poses that agree, a
    sensor not at rest): nothing is written."""


class ContactLost(CalibrationError):
    """A touch's contact did not hold at rest (the force fell away, or did not fall as the
    tool rose): that touch is redone."""


class OperatorDeclined(CalibrationError):
    """The operator did not say yes to the stated motion: nothing moved."""


class CellFileError(CalibrationError):
    """The cell file cannot be updated (unreadable, or the update would not load)."""
