"""A/B of the dry cell's spring push: a linear move (``drycell``) against force mode
(``drycell_force``, ``variants.spring_push_force_n``), the same seeded draws on the simulated
cell, one run. Issue #17 item 3: the executive uses force mode only where trials show it helps.

Per trial, from its run record: success, cycle, the push's time and distance, and the wrist
force's rise over its value when each step began (|F| − |F| at the start, raw FT 300 frames)
during the push and during the tuck that follows, whose start the push sets up.

Run: ``.venv/bin/python bench/force_push_ab.py [-n 20] [--jobs 2] [--seed 11]``;
writes ``bench/results/force_push_ab.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench._machine import machine
from bench._record import force_norm
from bench.trials import KEEP, keep_record
from sdi_hw.cli.trials import run_trials
from sdi_hw.record.reader import read_record

RESULTS = Path(__file__).parent / "results" / "force_push_ab.json"
ROWS = ("drycell", "drycell_force")


def _rise(t: np.ndarray, f: np.ndarray, t0: float, t1: float) -> float | None:
    """Largest |F| − |F|(t0) over [t0, t1] (N)."""
    window = (t >= t0) & (t <= t1)
    if not window.any():
        return None
    return float(f[window].max() - f[window][0])


def push_figures(record: str) -> dict[str, Any]:
    """The push's and the tuck's figures from one run record (None where it did not get there)."""
    r = read_record(record)
    states = dict(
        zip(
            (s["to"] for s in r.topic("/executive/state")),
            r.times_s("/executive/state"),
            strict=True,
        )
    )
    logs = list(zip(r.times_s("/log"), r.topic("/log"), strict=True))
    start = next((t for t, m in logs if m["message"] == "spring push"), None)
    pushed = next((m for _, m in logs if m["message"] == "force push"), None)
    t, f = force_norm(r)
    tuck, release = states.get("tuck"), states.get("release")
    return {
        "push_s": None if start is None or tuck is None else tuck - start,
        "push_mm": pushed["mm"] if pushed else None,
        "push_rise_n": None if start is None or tuck is None else _rise(t, f, start, tuck),
        "tuck_rise_n": None if tuck is None or release is None else _rise(t, f, tuck, release),
    }


def _median(rows: list[dict[str, Any]], key: str) -> float | None:
    vals = [r[key] for r in rows if r.get(key) is not None]
    return round(statistics.median(vals), 3) if vals else None


def summary(row: dict[str, Any]) -> dict[str, Any]:
    kept = [t for t in row["trials"] if not t.get("void")]
    return {
        "scenario": row["scenario"],
        "successes": row["successes"],
        "n_run": row.get("n_run", row["n"]),
        "void": row.get("void", 0),
        "failures": [
            {"trial": t["trial"], "cause": t.get("cause"), "fault": t.get("fault")}
            for t in kept
            if not t["success"]
        ],
        **{
            f"median_{k}": _median(kept, k)
            for k in ("cycle_s", "push_s", "push_mm", "push_rise_n", "tuck_rise_n")
        },
        "max_push_rise_n": max((t["push_rise_n"] or 0.0 for t in kept), default=None),
        "max_tuck_rise_n": max((t["tuck_rise_n"] or 0.0 for t in kept), default=None),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("-n", type=int, default=20)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=11)
    args = ap.parse_args()
    out: dict[str, Any] = {"what": __doc__.split("\n\n")[0], "machine": machine(), **vars(args)}
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-push-") as tmp:
        for name in ROWS:
            t0 = time.monotonic()
            row = run_trials(name, args.n, args.seed, Path(tmp) / name, args.jobs)
            for trial in row["trials"]:
                trial["kept"] = keep_record(trial, KEEP)
                rec = trial.pop("record", None)
                trial.update(push_figures(rec) if rec and Path(rec).exists() else {})
            row["wall_s"] = round(time.monotonic() - t0, 1)
            rows.append(row)
            print(
                f"{name}: {row['successes']}/{row['n']} in {row['wall_s']:.0f} s", file=sys.stderr
            )
    out["rows"] = [summary(r) for r in rows]
    out["trials"] = {r["scenario"]: r["trials"] for r in rows}
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out["rows"], indent=2))


if __name__ == "__main__":
    main()
