"""The steps before the paper's primitives (locate, grasp, locate hole, approach, contact G) on
the default card run of the simulated cell (``sdi run``'s options and noise), one run at a time.

Per run, from its record: success (the executive's ``done`` and the world's word), each step's
time and issue 18's figure, contact G reached (s after the start: the side search's trip, where
tilt begins); the contact's peak wrist force (|F| over contact G); and each contact search's
overtravel: how far the arm went on along the search after the force first rose 1 N above its
reading at the search's start, until it stopped. Medians, and with ``--label`` the file name's
tail, so the same bench on an earlier commit's checkout writes beside it.

Run: ``.venv/bin/python bench/approach.py [-n 3] [--label NAME]``;
writes ``bench/results/approach[-NAME].json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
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
from sdi_hw.record.reader import RunRecord, read_record
from sdi_hw.report import phase_spans
from sdi_hw.threads import share_gil_for_realtime

RESULTS = Path(__file__).parent / "results"
BEFORE = ("locate_part", "grasp", "locate_hole", "approach", "contact_g")
#: A contact search's touch: |F| this far above its reading when the search began (N).
TOUCH_N = 1.0


def overtravel_mm(r: RunRecord, start_s: float, end_s: float) -> list[float]:
    """Per guarded move (``move_until``) in [start_s, end_s] whose force rose ``TOUCH_N``: the
    arm's travel along the move from that touch to the deepest point before the next command."""
    cmds = [(t / 1e9, p) for t, p in r.messages.get("/commands", [])]
    tp = np.array(r.times_s("/ur/tcp_pose"))
    pos = np.array([p["pose"][:3] for p in r.topic("/ur/tcp_pose")], float)
    tf, f = force_norm(r)
    out = []
    for i, (t, p) in enumerate(cmds):
        if not (start_s <= t <= end_s) or p.get("command") != "move_until":
            continue
        t_next = cmds[i + 1][0] if i + 1 < len(cmds) else end_s
        d = np.asarray(p["args"]["direction"], float)
        d /= np.linalg.norm(d)
        window = (tf >= t) & (tf <= t_next)
        if window.sum() < 2:
            continue
        fw, tw = f[window], tf[window]
        above = np.flatnonzero(fw > fw[0] + TOUCH_N)
        if not len(above):
            continue  # a free stretch, or the back-off
        t_touch = tw[above[0]]
        along = pos @ d
        at_touch = float(np.interp(t_touch, tp, along))
        after = (tp >= t_touch) & (tp <= t_next + 0.05)
        deepest = float(along[after].max()) if after.any() else at_touch
        out.append(round(max(0.0, deepest - at_touch) * 1e3, 3))
    return out


def one(out_dir: Path) -> dict[str, Any]:
    o = event_loop.run(
        insert_once(load_scenario("card"), out_dir=out_dir, options=run_options(), report=False)
    )
    j = o.to_json()
    r = read_record(j["record"])
    t0 = r.times_s("/executive/state")[0]
    spans = {s: (a + t0, b + t0) for s, a, b in phase_spans(r)}
    phases = j.get("phases_s") or {}
    a, b = spans.get("contact_g", (None, None))
    peak = None
    over: list[float] = []
    if a is not None:
        tf, f = force_norm(r)
        w = (tf >= a) & (tf <= b)
        peak = round(float(f[w].max()), 2) if w.any() else None
        over = overtravel_mm(r, a, b)
    return {
        "success": bool(j["success"] and j.get("inserted") and not j.get("dropped")),
        "state": j["state"],
        "fault": j["fault"],
        "contact_g_reached_s": round(b - t0, 3) if b is not None else None,
        "phases_s": {k: round(phases[k], 3) for k in BEFORE if k in phases},
        "contact_peak_n": peak,
        "overtravel_mm": over,
        "cycle_s": j["cycle_s"],
    }


def _median(vals: list[float]) -> float | None:
    return round(statistics.median(vals), 3) if vals else None


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("-n", type=int, default=3, help="runs")
    ap.add_argument("--label", default="", help="the results file's tail (e.g. a commit)")
    args = ap.parse_args()
    share_gil_for_realtime()
    runs = []
    with tempfile.TemporaryDirectory(prefix="bench-approach-") as tmp:
        for i in range(args.n):
            row = one(Path(tmp) / str(i))
            runs.append(row)
            print(f"#{i + 1}: {json.dumps(row)}", file=sys.stderr)
    ok = [r for r in runs if r["contact_g_reached_s"] is not None]
    medians = {
        "contact_g_reached_s": _median([r["contact_g_reached_s"] for r in ok]),
        "contact_peak_n": _median([r["contact_peak_n"] for r in ok if r["contact_peak_n"]]),
        "overtravel_max_mm": max((max(r["overtravel_mm"] or [0.0]) for r in ok), default=None),
        "phases_s": {
            k: _median([r["phases_s"][k] for r in ok if k in r["phases_s"]]) for k in BEFORE
        },
    }
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    out = {
        "what": __doc__.split("\n\n")[0],
        "machine": machine(),
        "commit": commit,
        "goal": {"contact G reached (s)": 15.0, "overtravel (mm)": 1.0},
        "successes": sum(r["success"] for r in runs),
        "n": len(runs),
        "medians": medians,
        "runs": runs,
    }
    path = RESULTS / (f"approach-{args.label}.json" if args.label else "approach.json")
    RESULTS.mkdir(exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps({k: out[k] for k in ("successes", "n", "medians")}, indent=2))


if __name__ == "__main__":
    main()
