"""Pure guards: force-torque thresholds over a sample stream, gripper object status, vision.

A force guard projects each wrench sample's force on a unit direction (in the sensor frame) and
trips after ``samples`` consecutive readings at or beyond the threshold. Hysteresis: a reading
below ``threshold - hysteresis`` resets the count; a reading between the two neither counts
nor resets, so sensor noise around the threshold neither trips early nor keeps a real contact
from tripping.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from sdi_hw.config.task import Guard
from sdi_hw.executive.errors import NoObjectInGripper, NotSeen
from sdi_hw.executive.ports import GripOutcomeLike, LocatedLike, WrenchLike, force_norm_n


def unit(v: ArrayLike) -> np.ndarray:
    """``v`` scaled to length 1 (refuses a zero vector)."""
    a = np.asarray(v, float)
    n = float(np.linalg.norm(a))
    if n < 1e-12:
        raise ValueError("a guard direction must not be zero")
    return a / n


@dataclass
class ForceGuard:
    """A threshold on the force along ``direction`` (sensor frame; None: the force's norm)."""

    name: str
    threshold_n: float
    direction: np.ndarray | None = None
    samples: int = 3
    hysteresis_n: float = 0.5
    count: int = 0
    max_seen_n: float = field(default=float("-inf"))
    last: WrenchLike | None = None
    tripped_at: WrenchLike | None = None

    def __post_init__(self) -> None:
        if (
            self.threshold_n <= 0
            or self.samples < 1
            or not 0 <= self.hysteresis_n < self.threshold_n
        ):
            raise ValueError(
                f"guard {self.name}: need threshold > 0, samples >= 1, 0 <= hysteresis < threshold"
            )
        if self.direction is not None:
            self.direction = unit(self.direction)

    @classmethod
    def from_config(cls, name: str, cfg: Guard, direction: ArrayLike | None) -> ForceGuard:
        """A guard from config, measuring along ``direction`` (already in the sensor frame)."""
        return cls(
            name=name,
            threshold_n=cfg.threshold_n,
            direction=None if direction is None else unit(direction),
            samples=cfg.samples,
            hysteresis_n=cfg.hysteresis_n,
        )

    def value(self, s: WrenchLike) -> float:
        """The reading this guard compares: force along the direction, or the force's norm."""
        if self.direction is None:
            return force_norm_n(s)
        return float(np.dot(self.direction, s.force))

    def update(self, s: WrenchLike) -> bool:
        """Feed one sample; True once the guard has tripped (and it stays tripped)."""
        if self.tripped_at is not None:
            return True
        v = self.value(s)
        self.last = s
        self.max_seen_n = max(self.max_seen_n, v)
        if v >= self.threshold_n:
            self.count += 1
        elif v < self.threshold_n - self.hysteresis_n:
            self.count = 0
        if self.count >= self.samples:
            self.tripped_at = s
            return True
        return False

    def reset(self) -> None:
        self.count = 0
        self.max_seen_n = float("-inf")
        self.last = None
        self.tripped_at = None


def require_object(outcome: GripOutcomeLike, during: str) -> GripOutcomeLike:
    """The gripper must have stopped on the part; else ``NoObjectInGripper``."""
    if not outcome.object_detected:
        raise NoObjectInGripper(
            f"{during}: gripper ended '{outcome.outcome}' at {outcome.width_mm:.1f} mm "
            "without detecting the part"
        )
    return outcome


def require_sighting(
    located: LocatedLike | None, target: str, now_s: float, max_age_s: float
) -> np.ndarray:
    """The camera must have seen ``target`` recently, with a finite rigid pose; returns it."""
    if located is None or not located.seen or located.t_base_body is None:
        why = "" if located is None or not located.reason else f" ({located.reason})"
        raise NotSeen(f"camera did not see the {target}{why}")
    age = now_s - located.stamp
    if age > max_age_s:
        raise NotSeen(f"the {target}'s sighting is {age:.2f} s old (limit {max_age_s:.2f} s)")
    pose = np.asarray(located.t_base_body, float)
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        raise NotSeen(f"the {target}'s pose is not a finite 4x4 transform")
    r = pose[:3, :3]
    if not np.allclose(r.T @ r, np.eye(3), atol=1e-3):
        raise NotSeen(f"the {target}'s pose has no proper rotation")
    return pose
