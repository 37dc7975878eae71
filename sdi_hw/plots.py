"""Figures of the grasp map and of a plan's path over it (the paper's Figs. 3 and 7)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from sdi_hw.planner import Plan

PRIMITIVE_COLOURS = {
    "tilt": "tab:blue",
    "regrasp": "tab:orange",
    "tilt2": "tab:green",
    "tuck": "tab:red",
}


def draw_map(ax: Axes, gammas: np.ndarray, psis_deg: np.ndarray, boundary: np.ndarray) -> None:
    """Shade each γ's region θ < θ_max(ψ), darker for smaller regions (larger γ), as Fig. 3."""
    order = np.argsort(gammas)  # small γ = large region, drawn first and lightest
    shades = np.linspace(0.88, 0.25, len(gammas))
    for shade, k in zip(shades, order, strict=True):
        ax.fill_betweenx(psis_deg, 0, boundary[k], color=str(shade), lw=0)
        ax.plot(boundary[k], psis_deg, color="k", lw=0.6)
        j = len(psis_deg) // 3
        ax.text(boundary[k][j], psis_deg[j], f"{gammas[k]:.2g}", fontsize=7, ha="right")
    ax.set_xlim(0, 90)
    ax.set_ylim(90, 0)  # ψ = 0 at the top, as in the paper
    ax.set_xlabel("θ (deg)")
    ax.set_ylabel("ψ (deg)")


def draw_path(ax: Axes, plan: Plan) -> None:
    """The (θ, ψ) path of a plan, one colour per primitive, hollow where not in force closure."""
    for prim, colour in PRIMITIVE_COLOURS.items():
        pts = [w for w in plan.path if w.primitive == prim]
        if not pts:
            continue
        th = [w.theta_deg for w in pts]
        ps = [w.psi_deg for w in pts]
        ax.plot(th, ps, "-", color=colour, lw=1.5, label=prim)
        weak = [(w.theta_deg, w.psi_deg) for w in pts if not w.force_closure]
        if weak:
            wt, wp = zip(*weak, strict=True)
            ax.plot(wt, wp, "o", mfc="none", mec=colour, ms=3)
    if plan.path:
        ax.legend(loc="lower right", fontsize=8)


def save_map_png(path: str | Path, gammas, psis_deg, boundary, title: str) -> None:
    fig, ax = plt.subplots(figsize=(5.5, 5))
    draw_map(ax, np.asarray(gammas), np.asarray(psis_deg), np.asarray(boundary))
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def save_plan_png(path: str | Path, plan: Plan, psis_deg, boundary_at_gamma, gamma: float) -> None:
    fig, ax = plt.subplots(figsize=(5.5, 5))
    draw_map(ax, np.array([gamma]), np.asarray(psis_deg), np.asarray([boundary_at_gamma]))
    draw_path(ax, plan)
    ax.set_title(
        f"{plan.scenario}: δ0 = {plan.delta0_mm:g} mm, θ0 = {plan.theta0_deg:g}°, "
        f"window ({plan.theta_l_deg:.1f}°, {plan.theta_u_deg:.1f}°)",
        fontsize=9,
    )
    ax.axvline(plan.theta_l_deg, color="tab:purple", ls="--", lw=0.8)
    ax.axvline(plan.theta_u_deg, color="tab:purple", ls="--", lw=0.8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
