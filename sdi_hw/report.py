"""A run's PNG report: wrist forces over time with the phases shaded, and the θ–ψ path over the
grasp map (the paper's Figs. 3 and 7 side by side).

The report reads only the run record (``sdi_hw.record``); the grasp map is passed in, so the
report does not depend on how ``sdi_hw.mechanics`` computes it. Rendering uses matplotlib's Agg
canvas directly (no pyplot, no global backend switch), so it works headless and in threads.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from sdi_hw.record import RunRecord, read_record

#: Phase colours (shading of the force plot and the path segments); unknown phases are grey.
PHASE_COLOURS = {
    "locate_part": "#dddddd",
    "grasp": "#c6dbef",
    "locate_hole": "#eeeeee",
    "approach": "#d9f0d3",
    "contact_g": "#fdd0a2",
    "tilt": "#fcbba1",
    "regrasp": "#dadaeb",
    "tilt2": "#fc9272",
    "tuck": "#c7e9c0",
    "release": "#fee391",
    "verify": "#ffffcc",
    "aborted": "#fb6a4a",
    "fault": "#cb181d",
}
SEGMENT_COLOURS = {
    "pre_tilt": "#31a354",
    "tilt": "#e6550d",
    "regrasp": "#756bb1",
    "tilt2": "#de2d26",
    "tuck": "#238b45",
}


class GraspMapLike(Protocol):
    """A sampled map over θ (columns) and ψ (rows): nonzero where the grasp is in force
    closure (or a level, e.g. the largest γ that keeps it)."""

    theta_deg: Sequence[float]
    psi_deg: Sequence[float]
    closure: Any  # 2-D, shape (len(psi_deg), len(theta_deg))


@dataclass(frozen=True)
class GraspMap:
    theta_deg: Sequence[float] | np.ndarray
    psi_deg: Sequence[float] | np.ndarray
    closure: Any


def gamma_levels(grid: Any) -> GraspMap:
    """A (γ, θ, ψ) closure grid (``sdi_hw.mechanics.grasp_map``'s shape: ``gammas``,
    ``thetas_deg``, ``psis_deg``, ``closure[g, i, j]``) as one level per (ψ, θ): the largest
    γ in force closure there, 0 where none is — the paper's Fig. 3 curves as filled bands."""
    gammas = np.asarray(grid.gammas, float)
    closure = np.asarray(grid.closure, bool)  # (g, θ, ψ)
    levels = np.where(closure, gammas[:, None, None], 0.0).max(axis=0)  # (θ, ψ)
    return GraspMap(
        theta_deg=np.asarray(grid.thetas_deg, float),
        psi_deg=np.asarray(grid.psis_deg, float),
        closure=levels.T,
    )


def phase_spans(record: RunRecord) -> list[tuple[str, float, float]]:
    """(state, start, end) in seconds since the run's first state change."""
    states = record.messages.get("/executive/state", [])
    if not states:
        return []
    t0 = states[0][0] / 1e9
    ends = [t / 1e9 for t, _ in states[1:]]
    last = max([t / 1e9 for msgs in record.messages.values() for t, _ in msgs[-1:]] or [t0])
    out = []
    for (t, p), end in zip(states, [*ends, last], strict=True):
        out.append((str(p["to"]), t / 1e9 - t0, end - t0))
    return out


def _force_axes(ax: Any, record: RunRecord) -> None:
    states = record.messages.get("/executive/state", [])
    wr = record.messages.get("/ft300/wrench", [])
    t0 = (states[0][0] if states else (wr[0][0] if wr else 0)) / 1e9
    for state, a, b in phase_spans(record):
        if state in ("idle", "done", "retry"):
            continue
        ax.axvspan(a, b, color=PHASE_COLOURS.get(state, "#f0f0f0"), alpha=0.8, lw=0)
        ax.text(
            (a + b) / 2,
            1.0,
            state,
            transform=ax.get_xaxis_transform(),
            rotation=90,
            ha="center",
            va="top",
            fontsize=7,
            clip_on=True,
        )
    if wr:
        t = np.array([m[0] / 1e9 - t0 for m in wr])
        f = np.array([[m[1]["fx"], m[1]["fy"], m[1]["fz"]] for m in wr], float)
        for k, name in enumerate(("Fx", "Fy", "Fz")):
            ax.plot(t, f[:, k], lw=0.8, label=name)
        ax.plot(t, np.linalg.norm(f, axis=1), lw=1.2, color="k", label="|F|")
        ax.legend(loc="upper left", fontsize=8)
    ax.set_xlabel("time since start (s)")
    ax.set_ylabel("wrist force (N, sensor frame)")
    ax.set_title("Wrist force, phases shaded")


def _path_axes(ax: Any, record: RunRecord, grasp_map: GraspMapLike | None) -> None:
    if grasp_map is not None:
        th = np.asarray(grasp_map.theta_deg, float)
        ps = np.asarray(grasp_map.psi_deg, float)
        z = np.asarray(grasp_map.closure, float)
        if z.shape != (len(ps), len(th)):
            raise ValueError(
                f"grasp map: closure has shape {z.shape}, expected ({len(ps)}, {len(th)})"
            )
        levels = max(2, min(10, len(np.unique(z))))
        cs = ax.contourf(th, ps, z, levels=levels, cmap="Greys", alpha=0.5)
        ax.figure.colorbar(cs, ax=ax, label="map level (e.g. largest γ in closure)")
    plan = record.topic("/executive/plan")
    if plan:
        ax.plot(
            plan[-1]["theta_deg"], plan[-1]["psi_deg"], ls="--", color="0.3", lw=1, label="plan"
        )
    labelled: set[str] = set()
    for seg in record.topic("/executive/segment"):
        prim = str(seg.get("primitive", "?"))
        ax.plot(
            seg["theta_deg"],
            seg["psi_deg"],
            lw=2.5,
            color=SEGMENT_COLOURS.get(prim, "C0"),
            label=None if prim in labelled else prim,
        )
        labelled.add(prim)
    ax.set_xlim(0, 90)
    ax.set_ylim(90, 0)  # ψ = 0 at the top, as in the paper: regrasp goes down, tilt left
    ax.set_xlabel("θ (deg)")
    ax.set_ylabel("ψ (deg)")
    ax.set_title("θ–ψ path over the grasp map")
    if labelled or plan:
        ax.legend(loc="lower right", fontsize=8)


def render_report(
    record: RunRecord | str | Path,
    png_path: str | Path,
    *,
    grasp_map: GraspMapLike | None = None,
    title: str | None = None,
) -> Path:
    """Write the PNG report of a run record; returns its path."""
    rec = record if isinstance(record, RunRecord) else read_record(record)
    fig = Figure(figsize=(13, 5), dpi=110)
    FigureCanvasAgg(fig)
    ax_f, ax_p = fig.subplots(1, 2, gridspec_kw={"width_ratios": [2.2, 1]})
    _force_axes(ax_f, rec)
    _path_axes(ax_p, rec, grasp_map)
    summary = rec.topic("/executive/summary")
    heading = title or rec.path.stem
    if summary:
        s = summary[-1]
        outcome = "success" if s.get("success") else f"stopped ({s.get('state')})"
        verdict = s.get("verdict") or {}
        if s.get("state") == "unverified":
            outcome = f"unverified ({verdict.get('reason', '')})"
        extra = ""
        if s.get("cycle_s") is not None:
            extra = f", cycle {s['cycle_s']:.1f} s, regrasp {s.get('regrasp_s') or 0:.1f} s"
        heading = f"{heading}: {outcome}{extra}"
    if not rec.complete:
        heading += " [record recovered from an unfinished file]"
    fig.suptitle(heading)
    fig.tight_layout()
    out = Path(png_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out
