"""Force mode requests, checked before anything is sent (``IllegalRequest`` otherwise).

The arm complies along the selected axes of a task frame (the base's, the TCP's when force
mode starts, or any pose given in the base frame) so as to apply the given wrench, moving at
most at the given speeds; the control program ends it by itself after ``time_s``, at a stop,
and when the heartbeat is lost. The bounds below
are the driver's: a wrench well under the controller's protective stop, hand-guiding speeds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sdi_hw.drivers.ur import mailbox as mb
from sdi_hw.drivers.ur.errors import IllegalRequest
from sdi_hw.drivers.ur.limits import Vector, finite

#: The largest force (N) and torque (N·m) force mode may be asked to apply.
MAX_FORCE_N = 100.0
MAX_TORQUE_NM = 10.0
#: The largest compliant speed along (m/s) and about (rad/s) an axis.
MAX_SPEED_M_S = 0.25
MAX_RATE_RAD_S = 1.0
#: The longest force mode one request may hold (s).
MAX_TIME_S = 60.0
DEFAULT_LIMITS = (0.05, 0.05, 0.05, 0.3, 0.3, 0.3)
#: UR's defaults (``force_mode_set_damping`` 0.005, ``force_mode_set_gain_scaling`` 1).
DEFAULT_DAMPING = 0.005
DEFAULT_GAIN_SCALING = 1.0
FRAMES = ("base", "tool")


@dataclass(frozen=True, slots=True)
class ForceRequest:
    """A checked force-mode request: the two mailbox commands that start it."""

    setup: mb.Command
    #: Sets the task frame first (a frame given as a pose), else None.
    frame: mb.Command | None
    start: mb.Command

    @property
    def commands(self) -> list[mb.Command]:
        """In the order they are sent."""
        return [c for c in (self.setup, self.frame, self.start) if c is not None]


def force_request(
    wrench: Vector,
    selection: Sequence[bool | int],
    *,
    frame: str | Vector = "base",
    limits: Vector = DEFAULT_LIMITS,
    damping: float = DEFAULT_DAMPING,
    gain_scaling: float = DEFAULT_GAIN_SCALING,
    time_s: float,
) -> ForceRequest:
    """Check a request (see :meth:`Arm.force_mode`) and build its commands."""
    w = finite(wrench, 6, "wrench")
    if float(np.linalg.norm(w[:3])) > MAX_FORCE_N:
        raise IllegalRequest(f"force {np.linalg.norm(w[:3]):.1f} N exceeds {MAX_FORCE_N} N")
    if float(np.linalg.norm(w[3:])) > MAX_TORQUE_NM:
        raise IllegalRequest(f"torque {np.linalg.norm(w[3:]):.1f} N·m exceeds {MAX_TORQUE_NM}")
    sel = list(selection)
    if len(sel) != 6 or any(s not in (0, 1) for s in sel):
        raise IllegalRequest(f"selection must be six 0/1 (or bool) values, got {sel!r}")
    if not any(sel):
        raise IllegalRequest("force mode needs at least one compliant axis")
    if isinstance(frame, str):
        if frame not in FRAMES:
            raise IllegalRequest(f"frame must be one of {FRAMES} or a pose, got {frame!r}")
        kind, set_frame = mb.TaskFrame.TOOL if frame == "tool" else mb.TaskFrame.BASE, None
    else:
        kind, set_frame = mb.TaskFrame.SET, mb.force_frame(finite(frame, 6, "task frame"))
    lim = finite(limits, 6, "limits")
    caps = np.array([MAX_SPEED_M_S] * 3 + [MAX_RATE_RAD_S] * 3)
    if np.any(lim <= 0) or np.any(lim > caps):
        raise IllegalRequest(f"limits must be in (0, {caps.tolist()}], got {lim.tolist()}")
    if not (math.isfinite(damping) and 0.0 <= damping <= 1.0):
        raise IllegalRequest(f"damping must be in [0, 1], got {damping}")
    if not (math.isfinite(gain_scaling) and 0.0 <= gain_scaling <= 2.0):
        raise IllegalRequest(f"gain_scaling must be in [0, 2], got {gain_scaling}")
    if not (math.isfinite(time_s) and 0 < time_s <= MAX_TIME_S):
        raise IllegalRequest(f"time_s must be in (0, {MAX_TIME_S}], got {time_s}")
    mask = sum(1 << i for i, s in enumerate(sel) if s)
    return ForceRequest(
        mb.force_setup(lim, float(damping), float(gain_scaling)),
        set_frame,
        mb.force_mode(w, mask, kind, float(time_s)),
    )
