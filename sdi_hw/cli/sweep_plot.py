"""The PNG of a sweep (``sdi trials --sweep``): success rate with its 95 % interval over the
first swept parameter, one line per value of the second, and beneath it each cell's failures
stacked by cause."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def plot_sweep(result: dict[str, Any], path: Path) -> Path:
    """Draw ``sweep.run_sweep``'s result to ``path``; refused cells are marked, not drawn."""
    params = list(result["sweep"])
    first = params[0]
    xs = [str(v) for v in result["sweep"][first]]
    groups: dict[str, list[dict[str, Any]]] = {}
    for c in result["cells"]:
        rest = ", ".join(f"{k}={v}" for k, v in c["params"].items() if k != first)
        groups.setdefault(rest, []).append(c)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 7), sharex=False)
    width = 0.8 / max(1, len(groups))
    causes = sorted({k for c in result["cells"] for k in c["causes"]})
    colours = dict(zip(causes, plt.get_cmap("tab10")(np.arange(len(causes)) % 10), strict=True))
    for g, (label, cells) in enumerate(groups.items()):
        x = np.arange(len(cells)) + (g - (len(groups) - 1) / 2) * width * 0.5
        rate = np.array([np.nan if c["rate"] is None else c["rate"] for c in cells])
        lo = np.array([np.nan if c["ci95"] is None else c["ci95"][0] for c in cells])
        hi = np.array([np.nan if c["ci95"] is None else c["ci95"][1] for c in cells])
        top.errorbar(
            x, rate, yerr=[rate - lo, hi - rate], marker="o", capsize=4, label=label or None
        )
        for j, c in enumerate(cells):
            if c["refused"]:
                top.annotate("refused", (x[j], 0.02), rotation=90, fontsize=8, ha="center")
        bx = np.arange(len(cells)) + (g - (len(groups) - 1) / 2) * width
        base = np.zeros(len(cells))
        for cause in causes:
            h = np.array([c["causes"].get(cause, 0) for c in cells], float)
            bottom.bar(
                bx, h, width, bottom=base, color=colours[cause], label=cause if g == 0 else None
            )
            base += h
    for ax in (top, bottom):
        ax.set_xticks(np.arange(len(xs)), xs)
        ax.set_xlabel(first)
    top.set_ylim(-0.05, 1.05)
    top.set_ylabel("success rate (95 % Wilson)")
    top.set_title(f"{result['scenario']}: {result['n']} trials a cell, seed {result['seed']}")
    if len(groups) > 1:
        top.legend(fontsize=8)
    bottom.set_ylabel("failures by cause")
    if causes:
        bottom.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
