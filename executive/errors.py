"""The executive's errors: each names what failed; a fault keeps where, and the last readings.

A guarded move that never trips is the core's ``sdi_hw.errors.GuardNotTripped`` (one event, one
name, whether the arm or the executive's own backstop found it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from sdi_hw.errors import ConfigError, SdiError


class ExecutiveError(SdiError):
    """A step of the procedure failed; the run goes to ``fault``."""


class ScenarioRefused(ConfigError):
    """The scenario or plan cannot be run; raised before anything moves."""


class ForceLimitExceeded(ExecutiveError):
    """The wrist force went beyond ``thresholds.max_force_n`` during a motion."""


class NoObjectInGripper(ExecutiveError):
    """The gripper closed without detecting the part."""


class PartLost(ExecutiveError):
    """The part left the fingers between the grasp and the release (the health watcher's
    part presence: the 2F's object status, its finger position)."""


class NotSeen(ExecutiveError):
    """The camera did not find the part or the hole."""


class NotAtHome(ExecutiveError):
    """A run was asked for with the arm away from the cell's safe start, ``[poses].home``."""


class ArmSafetyStop(ExecutiveError):
    """The arm reported a protective stop or an emergency stop."""


class StepTimeout(ExecutiveError, TimeoutError):
    """A state's work outlived the state's deadline."""


class MotionTimeout(StepTimeout):
    """A motion (a servo stream or a linear move) was not done within its time budget."""


class ReportFailed(ExecutiveError):
    """The run's PNG report could not be drawn (the record stands)."""


class ReportTimeout(ReportFailed, TimeoutError):
    """The report drawer did not finish within its time."""


class SoftForceLimit(ExecutiveError):
    """The wrist force passed a phase's soft limit (below ``max_force_n``): the phase eases off
    (the compliant tuck catches it; it is no fault)."""

    def __init__(self, force_n: float) -> None:
        super().__init__(f"wrist force {force_n:.1f} N over the soft limit")
        self.force_n = force_n


@dataclass(frozen=True)
class Fault:
    """What failed, in which state, with the last readings (for the summary and the record)."""

    state: str
    error: str
    kind: str
    readings: dict[str, Any] = field(default_factory=dict)

    def describe(self) -> str:
        return f"fault in {self.state}: {self.kind}: {self.error}"
