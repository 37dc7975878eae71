"""The verified end: does the part lie in its pocket after the release? Pure checks on what a
real cell measures — the camera's sightings of the part's tag and the hole's tag from the same
frames, and the wrist wrench on the straight retreat out of the hole — never the world's truth.

The camera check places the part's box (``Scenario.part``: length, thickness, width) at the
part frame the part's tag gives (``ports.VisionPort``: origin at the middle of the part's top
end, z along the part) and asks that every corner lie inside the pocket (``Scenario.hole``:
floor, width, depth, in the hole frame the hole's tag gives: origin at G, x along the floor,
z out of the hole) within ``POCKET_TOL_MM``, its length within ``POCKET_TILT_DEG`` of the
floor. Both poses come from the same frames, so the camera's hand-eye error cancels out of
their relative pose.

The wrench check: the retreat is a pure translation, so the sensor's gravity load does not
change over it; a mean force that changes by more than ``RETREAT_LOAD_FRACTION`` of the part's
weight (at least ``RETREAT_MIN_N``) from the start of the retreat to its end says the part came
up with the fingers, or the fingers dragged on it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sdi_hw.config.task import Scenario
from sdi_hw.geometry import invert, se3

#: Every corner of the part's box within this of the pocket's walls and floor (mm): the camera
#: reads each tag within ~0.3 mm (``tests/test_world_tags.py``), the tag sits on the part within
#: a print's accuracy; the world's own verdict allows 1 mm.
POCKET_TOL_MM = 1.5
#: The part's length within this of the pocket's floor (deg; the world's verdict allows 5°).
POCKET_TILT_DEG = 5.0
#: The retreat's force change that says the part is still on the fingers: this fraction of the
#: part's weight, ...
RETREAT_LOAD_FRACTION = 0.5
#: ... at least this (N), ...
RETREAT_MIN_N = 0.2
#: ... and at least this many times the change's own noise (the FT 300's σ, 0.1-0.3 N a sample
#: in the trials, over the samples averaged).
RETREAT_SIGMAS = 4.0
#: Samples averaged at each end of the retreat.
RETREAT_SAMPLES = 10
GRAVITY_M_S2 = 9.81


@dataclass(frozen=True)
class Verdict:
    """The last look's word: ``confirmed`` (the part lies in its pocket) or why not."""

    confirmed: bool
    reason: str = ""
    #: What was measured (JSON-ready): the part's pose in the hole frame, the worst corner's
    #: distance outside the pocket, the tilt, the retreat's force change.
    measured: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"confirmed": self.confirmed, "reason": self.reason, "measured": self.measured}


def pocket_pose(sc: Scenario, t_base_hole: np.ndarray, from_g_mm: float = 0.0) -> np.ndarray:
    """The part frame as the part lies in its pocket, its lower end ``from_g_mm`` along the
    floor from G: z along the floor, x (the upper face's normal) out of the hole, the origin
    at the middle of the part's end half a thickness above the floor."""
    rot = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
    origin = ((sc.part.length_mm + from_g_mm) / 1e3, 0.0, sc.part.thickness_mm / 2e3)
    return np.asarray(t_base_hole, float) @ se3(rot, origin)


def part_corners_in_hole(sc: Scenario, t_base_hole: np.ndarray, t_base_part: np.ndarray) -> Any:
    """The part box's eight corners (m) in the hole frame, from the part frame's pose."""
    t, w, length = (sc.part.thickness_mm / 1e3, sc.part.width_mm / 1e3, sc.part.length_mm / 1e3)
    xs = np.array(
        [[sx * t / 2, sy * w / 2, z] for sx in (-1, 1) for sy in (-1, 1) for z in (-length, 0.0)]
    )
    local = invert(np.asarray(t_base_hole, float)) @ np.asarray(t_base_part, float)
    return xs @ local[:3, :3].T + local[:3, 3]


def pocket_excess_mm(sc: Scenario, corners_in_hole: Any) -> float:
    """How far (mm) the worst corner lies outside the pocket (≤ 0: all inside). A part thicker
    than the pocket is deep (the 14 mm dry cell in its 10 mm receptacle) stands proud of the
    rim: its top is bounded by its own thickness."""
    h = sc.hole
    floor, width = h.floor_mm / 1e3, h.width_mm / 1e3
    top = max(h.depth_mm, sc.part.thickness_mm) / 1e3
    c = np.asarray(corners_in_hole, float)
    out = np.concatenate(
        [
            -c[:, 0],
            c[:, 0] - floor,
            np.abs(c[:, 1]) - width / 2,
            -c[:, 2],
            c[:, 2] - top,
        ]
    )
    return float(out.max()) * 1e3


def pocket_verdict(
    sc: Scenario, t_base_hole: np.ndarray | None, t_base_part: np.ndarray | None
) -> Verdict:
    """The camera's verdict from the two sightings (None: the tag was not seen)."""
    if t_base_hole is None:
        return Verdict(False, "the last look did not see the hole's tag")
    if t_base_part is None:
        return Verdict(False, "the last look did not see the part's tag beside the hole's")
    local = invert(np.asarray(t_base_hole, float)) @ np.asarray(t_base_part, float)
    tilt = float(np.degrees(np.arcsin(min(1.0, abs(float(local[2, 2]))))))
    excess = pocket_excess_mm(sc, part_corners_in_hole(sc, t_base_hole, t_base_part))
    measured = {
        "part_in_hole_mm": [round(float(v) * 1e3, 2) for v in local[:3, 3]],
        "outside_mm": round(excess, 2),
        "tilt_deg": round(tilt, 2),
    }
    if excess > POCKET_TOL_MM:
        return Verdict(
            False,
            f"the part is not in its pocket: a corner lies {excess:.1f} mm outside it "
            f"(tolerance {POCKET_TOL_MM:g} mm)",
            measured,
        )
    if tilt > POCKET_TILT_DEG:
        return Verdict(
            False,
            f"the part does not lie flat in its pocket: {tilt:.1f}° off the floor "
            f"(tolerance {POCKET_TILT_DEG:g}°)",
            measured,
        )
    return Verdict(True, "", measured)


def retreat_bound_n(sc: Scenario, noise_n: float = 0.0) -> float:
    """The retreat's force change past which the part came up with the fingers (N): a share
    of its weight, at least ``RETREAT_MIN_N``, and ``RETREAT_SIGMAS`` times the change's own
    noise (a noisy sensor cannot see a light part: the bound says so rather than a false
    alarm)."""
    weight = RETREAT_LOAD_FRACTION * sc.part.mass_kg * GRAVITY_M_S2
    return max(weight, RETREAT_MIN_N, RETREAT_SIGMAS * noise_n)


def retreat_change_n(
    start: Sequence[Sequence[float]], end: Sequence[Sequence[float]]
) -> tuple[float, float]:
    """|mean force at the end − mean force at the start| (N) of the retreat's samples, and
    that difference's noise (N: the samples' scatter over their number, all three axes)."""
    if len(start) < 2 or len(end) < 2:
        raise ValueError("the retreat's wrench needs two samples or more at each end")
    a, b = np.asarray(start, float), np.asarray(end, float)
    change = float(np.linalg.norm(b.mean(axis=0) - a.mean(axis=0)))
    var = a.var(axis=0, ddof=1) / len(a) + b.var(axis=0, ddof=1) / len(b)
    return change, float(np.sqrt(var.sum()))


def with_retreat(v: Verdict, change_n: float | None, bound_n: float) -> Verdict:
    """The camera's verdict with the retreat's wrench added (None: not measured)."""
    if change_n is None:
        return v
    measured = {
        **v.measured,
        "retreat_force_change_n": round(change_n, 3),
        "retreat_bound_n": round(bound_n, 3),
    }
    if v.confirmed and change_n > bound_n:
        return Verdict(
            False,
            f"the wrist force changed {change_n:.2f} N on the retreat out of the hole (bound "
            f"{bound_n:.2f} N): the part came up with the fingers",
            measured,
        )
    return Verdict(v.confirmed, v.reason, measured)
