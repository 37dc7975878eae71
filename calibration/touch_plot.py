"""The PNG of a touch-off calibration's residuals (``sdi calibrate tcp`` and ``gripper``):
each touch's residual, dropped touches marked, the TCP figure drawn; for the gripper a second
panel with each opening's residual from the fitted stroke line and the stroke figure."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from sdi_hw.calibration.touch_fit import TouchFit

#: The figures (mm) drawn as dashed lines: TCP 0.3 mm, stroke line 0.2 mm (issue 15).
TCP_FIGURE_MM = 0.3
STROKE_FIGURE_MM = 0.2


def draw_touch_residuals(
    fit: TouchFit,
    labels: Sequence[str],
    path: Path,
    title: str,
    line: tuple[Sequence[int], Sequence[float]] | None = None,
) -> Path:
    """Bars of each used touch's residual (mm); ``line``: (counts, residuals mm) of the
    stroke line, a second panel."""
    panels = 2 if line is not None else 1
    fig, axes = plt.subplots(1, panels, figsize=(5 * panels + 1, 4), constrained_layout=True)
    ax = axes[0] if panels == 2 else axes
    ax.bar([labels[k] for k in fit.used], fit.residuals_mm, color="tab:blue")
    for k in fit.dropped:
        ax.axvline(labels[k], color="0.7", ls="--", lw=1)
    for sign in (1, -1):
        ax.axhline(sign * TCP_FIGURE_MM, color="tab:red", ls=":", lw=1)
    ax.set_xlabel("touch (tilt about the tool axis, deg)")
    ax.set_ylabel("residual (mm)")
    ax.set_title("touch-offs: fitted minus touched height")
    ax.tick_params(axis="x", labelrotation=45, labelsize=7)
    if line is not None:
        counts, res = line
        ax2 = axes[1]
        ax2.plot(counts, res, "o-", color="tab:green")
        for sign in (1, -1):
            ax2.axhline(sign * STROKE_FIGURE_MM, color="tab:red", ls=":", lw=1)
        ax2.set_xlabel("position count")
        ax2.set_ylabel("opening residual (mm)")
        ax2.set_title("stroke line: fitted minus measured opening")
    if fit.dropped:
        text = "; ".join(f"{labels[k]}: {why}" for k, why in sorted(fit.dropped.items()))
        fig.text(0.01, 0.01, f"dropped: {text}", fontsize=7, color="0.3")
    fig.suptitle(title)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
