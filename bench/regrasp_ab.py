"""The chunked regrasp beside the continuous one (``CellOptions.regrasp_continuous``) on the
default card run of the simulated cell (``sdi run``'s options, its default noise), one run at a
time, the two alternating.

Per run, from its record: success (the executive's ``done`` and the world's word), the regrasp's
and the cycle's time, and issue 18's ripple: on the raw FT 300 frames (``/ft300/wrench``) of the
regrasp, |F| minus its 1 s centred moving average, the 99th percentile of its size (the same in
the tuck, beside it). Medians side by side with their ratio to the chunked regrasp's; a third
mode runs the continuous regrasp at a faster rate (``--fast-rate``, 6 deg/s: the card's 69 deg
of ψ in 11.5 s, for issue 18's ≤ 12 s).

Run: ``.venv/bin/python bench/regrasp_ab.py [-n 3] [--scenario card]``;
writes ``bench/results/regrasp_ab.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench._machine import machine
from bench._record import force_norm
from sdi_hw import event_loop
from sdi_hw.cli.insertion import insert_once
from sdi_hw.config import load_scenario
from sdi_hw.executive.options import run_options
from sdi_hw.record.reader import read_record
from sdi_hw.report import phase_spans
from sdi_hw.threads import share_gil_for_realtime

RESULTS = Path(__file__).parent / "results" / "regrasp_ab.json"
#: (continuous, regrasp rate in deg/s or None for the scenario's) per mode.
MODES: dict[str, tuple[bool, float | None]] = {
    "chunked": (False, None),
    "continuous": (True, None),
}
#: The moving average's window (s) and the percentile of the ripple's size: issue 18's figure.
WINDOW_S = 1.0
PERCENTILE = 99.0


def ripple_n(t: np.ndarray, f: np.ndarray, t0: float, t1: float) -> float | None:
    """The 99th percentile of | |F| - its 1 s centred moving average | over [t0, t1] (N)."""
    inside = np.flatnonzero((t >= t0) & (t <= t1))
    if len(inside) < 10:
        return None
    c = np.concatenate([[0.0], np.cumsum(f)])
    lo = np.searchsorted(t, t[inside] - WINDOW_S / 2)
    hi = np.searchsorted(t, t[inside] + WINDOW_S / 2, side="right")
    mean = (c[hi] - c[lo]) / (hi - lo)
    return float(np.percentile(np.abs(f[inside] - mean), PERCENTILE))


def figures(record: str) -> dict[str, Any]:
    r = read_record(record)
    t, f = force_norm(r)
    states = r.times_s("/executive/state")
    t -= states[0] if states else 0.0  # phase_spans counts from the first state change
    spans = {state: (a, b) for state, a, b in phase_spans(r)}
    out: dict[str, Any] = {"ft_frames": len(t), "aims": len(r.topic("/gripper/aim"))}
    for phase in ("regrasp", "tuck"):
        t0, t1 = spans.get(phase, (None, None))
        out[f"{phase}_ripple_n"] = None if t0 is None else ripple_n(t, f, t0, t1)
        window = (t >= (t0 or 0)) & (t <= (t1 or 0))
        out[f"{phase}_max_n"] = float(f[window].max()) if window.any() else None
    return out


def one(name: str, continuous: bool, rate: float | None, out_dir: Path) -> dict[str, Any]:
    opt = dataclasses.replace(run_options(), regrasp_continuous=continuous)
    sc = load_scenario(name, {"speeds": {"regrasp_deg_s": rate}} if rate else None)
    o = event_loop.run(insert_once(sc, out_dir=out_dir, options=opt, report=False))
    j = o.to_json()
    row = {
        "success": bool(j["success"] and j.get("inserted") and not j.get("dropped")),
        "state": j["state"],
        "fault": j["fault"],
        "regrasp_s": j["regrasp_s"],
        "cycle_s": j["cycle_s"],
    }
    return {**row, **figures(j["record"])}


def _median(rows: list[dict[str, Any]], key: str) -> float | None:
    vals = [r[key] for r in rows if r.get(key) is not None]
    return round(statistics.median(vals), 3) if vals else None


KEYS = ("regrasp_s", "cycle_s", "regrasp_ripple_n", "tuck_ripple_n", "regrasp_max_n", "tuck_max_n")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("-n", type=int, default=3, help="runs of each")
    ap.add_argument("--scenario", default="card")
    ap.add_argument(
        "--fast-rate",
        type=float,
        default=6.0,
        help="a third mode: continuous at this regrasp rate (deg/s; 0: none)",
    )
    args = ap.parse_args()
    modes = dict(MODES)
    if args.fast_rate:
        modes[f"continuous_{args.fast_rate:g}deg_s"] = (True, args.fast_rate)
    share_gil_for_realtime()
    runs: dict[str, list[dict[str, Any]]] = {m: [] for m in modes}
    with tempfile.TemporaryDirectory(prefix="bench-regrasp-") as tmp:
        for i in range(args.n):
            for mode, (continuous, rate) in modes.items():
                r = one(args.scenario, continuous, rate, Path(tmp) / f"{mode}-{i}")
                runs[mode].append(r)
                print(f"{mode} #{i + 1}: {json.dumps(r)}", file=sys.stderr)
    medians = {
        m: {"successes": sum(r["success"] for r in rs), "n": len(rs)}
        | {k: _median(rs, k) for k in KEYS}
        for m, rs in runs.items()
    }
    a = medians["chunked"]
    ratios = {
        m: {k: round(b[k] / a[k], 3) if a[k] and b[k] is not None else None for k in KEYS}
        for m, b in medians.items()
        if m != "chunked"
    }
    out = {
        "what": __doc__.split("\n\n")[0],
        "machine": machine(),
        "scenario": args.scenario,
        "goal": {"card regrasp ripple p99 (N)": 2.9, "card regrasp (s)": 12.0},
        "medians": medians,
        "ratio_to_chunked": ratios,
        "runs": runs,
    }
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps({"medians": medians, "ratios": ratios}, indent=2))


if __name__ == "__main__":
    main()
