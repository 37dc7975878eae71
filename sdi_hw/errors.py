"""Project-wide error roots, so callers can catch by who is at fault."""


class SdiError(Exception):
    """Root of every error this project raises on purpose."""


class ConfigError(SdiError, ValueError):
    """A configuration or scenario value is missing, malformed or out of range."""


class InfeasiblePlan(SdiError):
    """The planner cannot find a safe (delta0, theta0) for the given part, gripper and friction."""


class GuardNotTripped(SdiError):
    """A guarded move ran out of distance, time or samples without its condition holding.

    One event, one class: the arm driver raises it from ``Arm.move_until`` (what it knows: the
    distance or the samples ran out), and the executive's force guards raise it naming the
    guard, its threshold and the largest reading seen."""

    def __init__(
        self,
        message: str,
        *,
        guard: str | None = None,
        threshold_n: float | None = None,
        max_seen_n: float | None = None,
        after_s: float | None = None,
    ) -> None:
        super().__init__(message)
        self.guard = guard
        self.threshold_n = threshold_n
        self.max_seen_n = max_seen_n
        self.after_s = after_s
