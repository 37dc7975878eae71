"""The part's weight on the wrist during a guarded search: gone means the part left the fingers.

A part that slips near the hole drops the few millimetres of the approach's clearance onto
the floor and may stand there between the pads, the fingers unmoved: the 2F still reports its
object held (issue 16). Only the wrench shows it. The search tares with the part hanging, so
from then on the part's weight leaving reads as a steady force of −(its weight) along gravity
(in the sensor frame), plus the drag of the pads sliding down along the standing part (on the
simulated cell's card 0.14–0.18 N beside its 0.20 N). A search that ends untripped with the
reading there over its last ``WINDOW`` samples did not miss the hole: the part had gone.

Watched at the end only, not while the search runs: in the free stretch at 30 mm/s the
simulated cell's vertical card and dry cell read 0.15–0.2 N along gravity with the part held
(one trial each, seed 23), as much as a light part's weight.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from numpy.typing import ArrayLike

from sdi_hw.executive.errors import PartLost
from sdi_hw.executive.ports import WrenchLike

#: Samples averaged (the FT 300's 100 Hz: 0.2 s).
WINDOW = 20
#: The mean along gravity must reach below −(this share of the weight) ...
WEIGHT_SHARE = 0.5
#: ... and stay above −(the weight + this): the pads' drag on a part they slide along (N).
DRAG_N = 0.5
#: ... and below zero by this many standard errors of that mean (a light part on a noisy
#: sensor cannot be seen: then nothing is claimed).
SIGMAS = 4.0


class WeightWatch:
    """The force along gravity (sensor frame) since a tare taken with the part hanging."""

    def __init__(self, weight_n: float, gravity_sensor: ArrayLike, window: int = WINDOW) -> None:
        g = np.asarray(gravity_sensor, float)
        self.weight_n = float(weight_n)
        self.gravity = g / np.linalg.norm(g)
        self._along: deque[float] = deque(maxlen=window)

    def update(self, s: WrenchLike) -> None:
        self._along.append(float(np.dot(self.gravity, s.force)))

    def mean_n(self) -> float | None:
        """The window's mean force along gravity (N), once the window is full."""
        if len(self._along) < (self._along.maxlen or 0):
            return None
        return float(np.mean(self._along))

    def gone(self) -> bool:
        """The part's weight has left the wrist, over the whole window."""
        mean = self.mean_n()
        if mean is None:
            return False
        a = np.asarray(self._along)
        stderr = float(a.std(ddof=1)) / np.sqrt(len(a))
        near = WEIGHT_SHARE * self.weight_n <= -mean <= self.weight_n + DRAG_N
        return near and -mean >= SIGMAS * stderr

    def error(self, guard: str) -> PartLost:
        mean = self.mean_n() or 0.0
        return PartLost(
            f"part lost: guard {guard!r} never tripped and the part's weight "
            f"({self.weight_n:.2f} N) has left the wrist (force along gravity {mean:+.2f} N "
            "since the tare with the part hanging)"
        )
