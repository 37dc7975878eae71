"""The arm's positioning error: where the physical flange goes is not quite where it was told.

The paper's platform (a UR10) "is known to be ± 0.1 mm" (Section V-D, the manufacturer's
repeatability). The world applies it to the flange's set-point (the mocap body), never to what
the controller fake reports: the drivers read the commanded pose back, as from a real arm, and
only the forces and the camera can tell. Two parts, each bounded per axis of the base frame, so
that the sum stays within the paper's figure:

- a constant offset for the whole run (``offset_m``: how this arm, mounted and warm, misses);
- a per-move error (each axis uniform in ± ``per_move_m``), drawn afresh whenever the command
  starts moving after ``MOVE_GAP_S`` at rest, from its own seeded generator, and reached at no
  more than ``SLEW_M_S`` (the error of a move settles in while it moves; a step of 0.1 mm into
  a stiff contact would be a 6 N jolt no real arm gives).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sdi_hw.errors import ConfigError
from sdi_hw.fakes.world.base import Array

#: The command resting this long (world time, s) before it changes again starts a new move.
MOVE_GAP_S = 0.1
#: How fast the applied error follows a new move's error (m/s): 0.1 mm in 0.1 s.
SLEW_M_S = 0.001


@dataclass(frozen=True)
class ArmErrorSpec:
    """The arm's positioning error for one world (m; ``seed`` for the per-move draws)."""

    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    per_move_m: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (self.per_move_m >= 0 and np.isfinite(self.per_move_m)):
            raise ConfigError(f"arm error: per-move bound {self.per_move_m!r} m: must be >= 0")
        if len(self.offset_m) != 3 or not np.isfinite(self.offset_m).all():
            raise ConfigError(f"arm error: offset {self.offset_m!r} m: three finite numbers")


class ArmError:
    """The error to add to the commanded flange position, step by step (world thread)."""

    def __init__(self, spec: ArmErrorSpec) -> None:
        self.spec = spec
        self._rng = np.random.default_rng([spec.seed, 0xA12])
        self._offset = np.asarray(spec.offset_m, float)
        self._move = np.zeros(3)
        self._applied = self._offset.copy()
        self._last_cmd_s = -np.inf
        #: How many moves drew their own error, and the largest applied error seen (m).
        self.moves = 0
        self.max_applied_m = float(np.abs(self._applied).max())

    def commanded(self, now_s: float) -> None:
        """The command changed at world time ``now_s``: a new move after a rest draws its
        error."""
        if now_s - self._last_cmd_s >= MOVE_GAP_S and self.spec.per_move_m > 0:
            b = self.spec.per_move_m
            self._move = self._rng.uniform(-b, b, 3)
            self.moves += 1
        self._last_cmd_s = now_s

    def step(self, dt: float) -> Array:
        """The error to apply this step (base frame, m), slewing toward the move's."""
        goal = self._offset + self._move
        self._applied = self._applied + np.clip(goal - self._applied, -SLEW_M_S * dt, SLEW_M_S * dt)
        self.max_applied_m = max(self.max_applied_m, float(np.abs(self._applied).max()))
        return self._applied

    def report(self) -> dict[str, object]:
        """What was applied, for the trial's record (mm)."""
        return {
            "offset_mm": [round(float(v) * 1e3, 4) for v in self._offset],
            "per_move_mm": self.spec.per_move_m * 1e3,
            "moves": self.moves,
            "max_applied_mm": round(self.max_applied_m * 1e3, 4),
        }
