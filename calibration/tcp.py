"""``sdi calibrate tcp``: the fingertips' midpoint (the TCP) in the flange frame, by
force-guarded touch-offs on the table from several tool orientations.

After one untilted touch that finds the table below, the tool touches it tilted about its x
axis by ±``small_deg`` and ±``large_deg`` (t_y from the sign, t_z and the table's height from
the two sizes) and about its y axis by ±``y_deg`` (t_x, and how far the fingertips reach
along x); ``touch_fit.fit_touches`` fits them (with its data checks). The fingertips' half
width along y is the scenario's ``finger_width_mm / 2`` (on a real cell: measure the pads).
The gripper does not move. Motion: ``touch.py``, stated first, nothing moves without a yes.

What it writes (``file_updates``): the translation of ``[ur] tcp`` (its rotation kept) — the
one fingertip offset of the cell, which the executive, the drivers and the simulated cell all
read — and its id in ``[calibration]``.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from sdi_hw.calibration import motion
from sdi_hw.calibration.errors import CalibrationRefused
from sdi_hw.calibration.records import new_id, record_paths, write_record
from sdi_hw.calibration.touch import Say, Tilt, Toucher, TouchOptions, bounds_text
from sdi_hw.calibration.touch_fit import Touch, TouchFit, fit_touches
from sdi_hw.calibration.touch_plot import draw_touch_residuals
from sdi_hw.config import load_scenario
from sdi_hw.config.cell import CellConfig
from sdi_hw.executive.cell import connect_arm, connect_ft

#: ``--check``: the file's TCP within this of the measurement (m; issue 15's figure).
CHECK_TCP_M = 0.0003
#: The largest tilt (deg): beyond it the palm (60 mm behind the fingertips, 30 mm either side
#: along y on a 2F-85) would come down first.
MAX_TILT_DEG = 60.0


@dataclass(frozen=True)
class TCPOptions:
    """The tilts (deg) of the touches and how each touch moves."""

    small_deg: float = 15.0
    large_deg: float = 50.0
    y_deg: float = 30.0
    touch: TouchOptions = field(default_factory=TouchOptions)

    def check(self) -> None:
        for name, v in (("small", self.small_deg), ("large", self.large_deg), ("y", self.y_deg)):
            if not 0 <= v <= MAX_TILT_DEG:
                raise CalibrationRefused(f"tcp tilt {name} = {v} deg: in [0, {MAX_TILT_DEG}]")

    def tilts(self) -> list[Tilt]:
        """In an order that turns little between touches."""
        s, big, y = self.small_deg, self.large_deg, self.y_deg
        return [Tilt("x", d) for d in (big, s, -s, -big)] + [Tilt("y", y), Tilt("y", -y)]


@dataclass(frozen=True)
class TCPCalibration:
    """One run: its id, the fit, the touches, where its record went."""

    cal_id: str
    fit: TouchFit
    touches: list[Touch]
    tilts: list[Tilt]
    record: Path
    png: Path
    #: The rotation of ``[ur] tcp`` (kept as it was).
    rotation: tuple[float, ...] = (0.0, 0.0, 0.0)

    def file_updates(self) -> dict[tuple[str, ...], Any]:
        return {
            ("ur", "tcp"): [*self.fit.tcp_m, *self.rotation],
            ("calibration", "tcp"): self.cal_id,
        }

    def check_against(self, cfg: CellConfig) -> dict[str, Any]:
        off = float(np.linalg.norm(np.subtract(self.fit.tcp_m, cfg.ur.tcp[:3])))
        return {"tcp_m": off, "limit_m": CHECK_TCP_M, "ok": off <= CHECK_TCP_M}

    def to_json(self) -> dict[str, Any]:
        return {"id": self.cal_id, **self.fit.to_json(), "record": str(self.record)}


def half_width_m(cfg: CellConfig) -> float:
    """The fingertips' half width along the tool's y (m): the scenario's pads."""
    return load_scenario(cfg.scenario).gripper.finger_width_mm / 2000


def max_reach_m(cfg: CellConfig) -> float:
    """The farthest the fingertips may reach along x (m): fully open, plus a pad."""
    g = load_scenario(cfg.scenario).gripper
    return (g.max_opening_mm / 2 + g.finger_thickness_mm) / 1000


def statement(toucher: Toucher, tilts: list[Tilt]) -> str:
    head = f"sdi calibrate tcp will touch the table with the fingertips {len(tilts) + 1} times:"
    return "\n".join(
        [
            head,
            bounds_text(toucher.start, toucher.top_z, tilts, toucher.opts),
            "The gripper does not move.",
        ]
    )


async def calibrate_tcp(
    cfg: CellConfig, opts: TCPOptions, confirm: motion.Confirm, out_dir: str | Path, say: Say
) -> TCPCalibration:
    """The whole procedure on ``cfg``'s arm and FT 300 (the module's docstring)."""
    opts.check()
    tilts = opts.tilts()
    b, reach = half_width_m(cfg), max_reach_m(cfg)
    async with contextlib.AsyncExitStack() as stack:
        arm = await connect_arm(cfg.ur, stack)
        ft = await connect_ft(msgspec.structs.replace(cfg.ft300, payload_kg=None), stack)
        toucher = Toucher(arm, ft, cfg.ur, opts.touch, say)
        toucher.top_z = toucher.top_for(tilts, reach, b)
        await motion.confirm_or_stop(confirm, statement(toucher, tilts))
        touches = await touch_all(toucher, tilts, reach, b, say)
    fit = fit_touches(touches, b)
    cal_id = new_id("tcp")
    record, png = record_paths(out_dir, cal_id)
    cal = TCPCalibration(cal_id, fit, touches, tilts, record, png, tuple(cfg.ur.tcp[3:]))
    labels = [f"{t.axis}{t.deg:+.0f}" for t in tilts]
    draw_touch_residuals(fit, labels, png, f"sdi calibrate tcp: {cal_id}")
    write_record(record, cal_id, "tcp", record_body(fit, touches, labels, png))
    say(f"TCP {np.round(np.multiply(fit.tcp_m, 1000), 2).tolist()} mm; record {record}")
    return cal


async def touch_all(
    toucher: Toucher, tilts: list[Tilt], reach: float, b: float, say: Say
) -> list[Touch]:
    """Find the surface, then one touch per tilt (progress to ``say``); back to the start."""
    touches: list[Touch] = []
    try:
        await toucher.find_surface()
        for k, tilt in enumerate(tilts):
            say(f"touch {k + 1}/{len(tilts)}: tilted {tilt.deg:+.0f} deg about {tilt.axis}")
            touches.append(await toucher.touch(tilt, reach, b))
    finally:
        with contextlib.suppress(Exception):  # best effort; the arm's own limits still hold
            say("back to the start")
            await toucher.back_to_start()
    return touches


def record_body(
    fit: TouchFit, touches: list[Touch], labels: list[str], png: Path
) -> dict[str, Any]:
    """The record's touches and fit (shared with the gripper's procedure)."""
    return {
        **fit.to_json(),
        "touches": [
            {
                "tilt": label,
                "group": t.group,
                "r_base_flange": np.asarray(t.r_base_flange).tolist(),
                "p_base_flange": np.asarray(t.p_base_flange).tolist(),
            }
            for label, t in zip(labels, touches, strict=True)
        ],
        "png": str(png),
    }
