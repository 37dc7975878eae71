"""The PNGs of ``sdi calibrate camera``'s and ``hand-eye``'s residuals: per-view reprojection
RMS (the views dropped as outliers marked), and where the residuals lie (the camera: each
corner's residual over the image, drawn 100× long; the hand-eye: the board's position in the
base from each view alone, about their mean)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

from sdi_hw.calibration.camera_fit import CameraFit
from sdi_hw.calibration.hand_eye_fit import HandEyeFit

#: Residual arrows over the image are drawn this many times their length.
ARROW_SCALE = 100.0


def draw_camera_residuals(fit: CameraFit, size: tuple[int, int], path: Path, title: str) -> Path:
    fig, (ax_v, ax_i) = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    _view_bars(ax_v, fit.used, fit.view_rms_px, fit.dropped)
    for pts, res in zip(fit.points, fit.residuals, strict=True):
        ax_i.quiver(
            pts[:, 0],
            pts[:, 1],
            res[:, 0],
            res[:, 1],
            angles="xy",
            scale_units="xy",
            scale=1.0 / ARROW_SCALE,
            width=0.002,
        )
    ax_i.set_xlim(0, size[0])
    ax_i.set_ylim(size[1], 0)
    ax_i.set_aspect("equal")
    ax_i.set_title(f"residuals over the image (×{ARROW_SCALE:.0f}); RMS {fit.rms_px:.3f} px")
    fig.suptitle(title)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def draw_hand_eye_residuals(fit: HandEyeFit, path: Path, title: str) -> Path:
    fig, (ax_v, ax_b) = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    _view_bars(ax_v, fit.used, fit.view_rms_px, fit.dropped)
    pos = 1000 * np.asarray(fit.board_positions)
    dev = pos - pos.mean(axis=0)
    labels = [str(k + 1) for k in fit.used]
    x = np.arange(len(labels))
    for i, axis in enumerate("xyz"):
        ax_b.bar(x + (i - 1) * 0.27, dev[:, i], width=0.27, label=axis)
    ax_b.set_xticks(x, labels)
    ax_b.set_xlabel("view")
    ax_b.set_ylabel("board position from this view − mean (mm)")
    s = fit.board_scatter
    ax_b.set_title(
        f"board in base via PnP and X: RMS {s['position_rms_mm']:.3f} mm, "
        f"{s['rotation_rms_deg']:.3f} deg"
    )
    ax_b.legend()
    fig.suptitle(f"{title} ({fit.method})")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _view_bars(ax: Axes, used: list[int], rms: list[float], dropped: dict[int, str]) -> None:
    ax.bar([k + 1 for k in used], rms, color="tab:blue", label="used")
    for k in dropped:
        ax.axvline(k + 1, color="0.7", ls="--", lw=1)
    ax.set_xlabel("view")
    ax.set_ylabel("reprojection RMS (px)")
    ax.set_title("per view" + (f"; dropped: {sorted(k + 1 for k in dropped)}" if dropped else ""))
