"""Project-wide error roots, so callers can catch by who is at fault."""


class SdiError(Exception):
    """Root of every error this project raises on purpose."""


class ConfigError(SdiError, ValueError):
    """A configuration or scenario value is missing, malformed or out of range."""


class InfeasiblePlan(SdiError):
    """The planner cannot find a safe (delta0, theta0) for the given part, gripper and friction."""
