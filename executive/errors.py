"""The executive's errors: each names what failed; a fault keeps where, and the last readings."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from sdi_hw.errors import ConfigError, SdiError


class ExecutiveError(SdiError):
    """A step of the procedure failed; the run goes to ``fault``."""


class ScenarioRefused(ConfigError):
    """The scenario or plan cannot be run; raised before anything moves."""


class GuardTimeout(ExecutiveError):
    """A force guard never tripped within its move's time (and distance) budget."""

    def __init__(self, guard: str, threshold_n: float, max_seen_n: float, after_s: float) -> None:
        self.guard = guard
        self.threshold_n = threshold_n
        self.max_seen_n = max_seen_n
        self.after_s = after_s
        super().__init__(
            f"guard {guard!r} never tripped: threshold {threshold_n:.2f} N, "
            f"largest reading {max_seen_n:.2f} N in {after_s:.2f} s"
        )


class GuardNotTripped(ExecutiveError):
    """A guarded move covered its whole distance (or its samples ended) without tripping."""


class ForceLimitExceeded(ExecutiveError):
    """The wrist force went beyond ``thresholds.max_force_n`` during a motion."""


class NoObjectInGripper(ExecutiveError):
    """The gripper closed without detecting the part (or lost it)."""


class NotSeen(ExecutiveError):
    """The camera did not find the part or the hole."""


class ArmSafetyStop(ExecutiveError):
    """The arm reported a protective stop or an emergency stop."""


class StepTimeout(ExecutiveError):
    """A state's work outlived the state's deadline."""


class MotionTimeout(StepTimeout):
    """A motion (a servo stream or a linear move) was not done within its time budget."""


@dataclass(frozen=True)
class Fault:
    """What failed, in which state, with the last readings (for the summary and the record)."""

    state: str
    error: str
    kind: str
    readings: dict[str, Any] = field(default_factory=dict)

    def describe(self) -> str:
        return f"fault in {self.state}: {self.kind}: {self.error}"
