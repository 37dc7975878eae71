"""2F gripper register codec: command registers out, status registers in, units (pure).

Register layout (spec §2.2–2.4): the command block at 1000 and the status block at 2000,
byte 2k is the high byte of register base + k. Nothing here does I/O or reads a clock.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from sdi_hw.config.robotiq import GripperModelSpec
from sdi_hw.drivers.robotiq.errors import (
    GripperCommandError,
    GripperFault,
    ModbusReplyError,
    gripper_fault,
)

COMMAND_ADDRESS = 1000
STATUS_ADDRESS = 2000
STATUS_COUNT = 3
COMMAND_COUNT = 3


class Activation(IntEnum):
    """gSTA."""

    RESET = 0
    IN_PROGRESS = 1
    UNUSED = 2
    COMPLETE = 3


class ObjectStatus(IntEnum):
    """gOBJ (meaningful while gGTO = 1)."""

    MOVING = 0
    CONTACT_OPENING = 1
    CONTACT_CLOSING = 2
    AT_POSITION = 3


MAJOR_FAULTS = frozenset(range(0x0A, 0x10))


@dataclass(frozen=True)
class GripperStatus:
    """The decoded status block (registers 2000–2002)."""

    gACT: int
    gGTO: int
    gSTA: Activation
    gOBJ: ObjectStatus
    gFLT: int
    kFLT: int
    gPR: int
    gPO: int
    gCU: int

    @property
    def activated(self) -> bool:
        return self.gACT == 1 and self.gSTA == Activation.COMPLETE

    @property
    def current_ma(self) -> float:
        """Motor current: gCU × 10 mA (spec §2.4)."""
        return self.gCU * 10.0

    @property
    def major_fault(self) -> bool:
        return self.gFLT in MAJOR_FAULTS

    def fault(self) -> GripperFault | None:
        """The typed error for gFLT, or None when there is no fault."""
        return gripper_fault(self.gFLT) if self.gFLT else None


def decode_status(registers: list[int]) -> GripperStatus:
    """Decode three status registers ``r0 r1 r2`` (spec §2.4)."""
    if len(registers) < STATUS_COUNT:
        raise ModbusReplyError(f"need {STATUS_COUNT} status registers, got {len(registers)}")
    r0, r1, r2 = registers[:3]
    if not all(0 <= r <= 0xFFFF for r in (r0, r1, r2)):
        raise ModbusReplyError(f"status registers are 16-bit, got {registers[:3]}")
    return GripperStatus(
        gACT=r0 >> 8 & 1,
        gGTO=r0 >> 11 & 1,
        gSTA=Activation(r0 >> 12 & 3),
        gOBJ=ObjectStatus(r0 >> 14 & 3),
        gFLT=r1 >> 8 & 0x0F,
        kFLT=r1 >> 12 & 0x0F,
        gPR=r1 & 0xFF,
        gPO=r2 >> 8,
        gCU=r2 & 0xFF,
    )


def encode_command(
    *,
    act: bool,
    gto: bool = False,
    atr: bool = False,
    ard: bool = False,
    position: int = 0,
    speed: int = 0,
    force: int = 0,
) -> list[int]:
    """The three command registers 1000–1002 (spec §2.3)."""
    for name, value in (("position", position), ("speed", speed), ("force", force)):
        if not 0 <= value <= 255:
            raise GripperCommandError(f"{name} {value} is not a byte (0..255)")
    action = int(act) | int(gto) << 3 | int(atr) << 4 | int(ard) << 5
    return [action << 8, position & 0xFF, (speed & 0xFF) << 8 | (force & 0xFF)]


class StrokeMap:
    """Position count ↔ finger opening in mm, piecewise linear through calibration points.

    The linkage makes the real curve only roughly linear (spec §2.8), so calibration may give
    several points; with none, the model's nominal two-point mapping is used.

    ``commandable_mm``: the widths a caller may ask for (default: the points' own range). A
    width in it that the fingers cannot reach goes to the nearer end stop: :meth:`for_model`
    takes the model's datasheet stroke (0 mm to ``stroke_mm``), so "closed" (0 mm) on a 2F
    whose calibrated line ends 1.6 mm apart at the closed stop is that stop's count, not a
    refusal.
    """

    def __init__(
        self,
        points: list[tuple[int, float]],
        commandable_mm: tuple[float, float] | None = None,
    ) -> None:
        if len(points) < 2:
            raise ValueError("a stroke map needs at least two (count, mm) points")
        pts = sorted((int(c), float(mm)) for c, mm in points)
        counts = np.array([c for c, _ in pts], float)
        mms = np.array([mm for _, mm in pts], float)
        if np.any(np.diff(counts) <= 0) or np.any(np.diff(mms) >= 0):
            raise ValueError(
                "stroke points must have distinct counts and openings falling with count"
            )
        self._counts = counts
        self._mms = mms
        lo, hi = commandable_mm if commandable_mm is not None else (mms[-1], mms[0])
        self._commandable = (min(float(lo), float(mms[-1])), max(float(hi), float(mms[0])))

    @classmethod
    def for_model(cls, spec: GripperModelSpec, calibration: list[tuple[int, float]] | None = None):
        points = list(calibration) if calibration else spec.nominal_stroke()
        return cls(points, commandable_mm=(0.0, spec.stroke_mm))

    @property
    def max_mm(self) -> float:
        return float(self._mms[0])

    @property
    def min_mm(self) -> float:
        return float(self._mms[-1])

    def to_mm(self, count: int) -> float:
        return float(np.interp(count, self._counts, self._mms))

    def to_count(self, mm: float) -> int:
        """The count for an opening, an unreachable but commandable one at the nearer end stop
        (the class's docstring; reversed arrays because np.interp wants rising x)."""
        lo, hi = self._commandable
        if not lo - 1e-9 <= mm <= hi + 1e-9:
            raise GripperCommandError(
                f"width {mm:.2f} mm is outside the stroke {lo:.1f}..{hi:.1f} mm"
            )
        return round(float(np.interp(mm, self._mms[::-1], self._counts[::-1])))


def _to_byte(value: float, lo: float, hi: float, what: str, unit: str) -> int:
    if not lo - 1e-9 <= value <= hi + 1e-9:
        raise GripperCommandError(f"{what} {value:g} {unit} is outside {lo:g}..{hi:g} {unit}")
    return round((value - lo) / (hi - lo) * 255)


def speed_byte(spec: GripperModelSpec, speed_mm_s: float) -> int:
    """rSP for a finger speed (linear over the datasheet range, spec §2.8)."""
    return _to_byte(speed_mm_s, *spec.speed_range_mm_s, "speed", "mm/s")


def force_byte(spec: GripperModelSpec, force_n: float) -> int:
    """rFR for a grip force (linear over the datasheet range; no exact conversion exists)."""
    return _to_byte(force_n, *spec.force_range_n, "force", "N")
