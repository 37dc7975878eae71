"""The expedited card through ``sdi run``'s own code (``sdi_hw.cli.insertion.insert_once``: a
child ``sdi sim``, the real drivers over the wire), N times, against the paper's figures: cycle
(contact G → release) ≤ 7 s on average, regrasp ≤ 2.5 s.

Each run's cycle, regrasp, phases, the contact guards' trip values and the peak wrist force
per phase (from the run record) go to ``bench/results/expedited.json`` with the mean and max
against the goals. The runs are real-time: run it alone (``flock /tmp/sdi-run.lock``).

Run: ``flock /tmp/sdi-run.lock .venv/bin/python bench/expedited.py [-n 5]``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench._machine import machine
from sdi_hw.cli.insertion import insert_once
from sdi_hw.config import load_scenario
from sdi_hw.record.reader import read_record

RESULTS = Path(__file__).parent / "results" / "expedited.json"
CYCLE_GOAL_S = 7.0
REGRASP_GOAL_S = 2.5


def record_figures(path: Path) -> dict[str, Any]:
    """Peak |F| per phase and the contact guards' trip values, from a run record."""
    rec = read_record(path)
    states = [(t / 1e9, p["to"]) for t, p in rec.messages.get("/executive/state", [])]
    wrench = [
        (t / 1e9, float(np.linalg.norm([p["fx"], p["fy"], p["fz"]])))
        for t, p in rec.messages.get("/ft300/wrench", [])
    ]
    peaks: dict[str, float] = {}
    for i, (t0, name) in enumerate(states):
        t1 = states[i + 1][0] if i + 1 < len(states) else float("inf")
        fs = [f for t, f in wrench if t0 <= t < t1]
        if fs and name not in ("done", "aborted", "fault"):
            peaks[name] = round(max(fs), 2)
    trips = {
        p["message"].split()[1]: round(float(p["value_n"]), 2)
        for p in rec.topic("/log")
        if p.get("message", "").startswith("guard ") and "value_n" in p
    }
    return {"peak_force_n": peaks, "trip_n": trips}


async def one_run(tmp: Path) -> dict[str, Any]:
    t0 = time.monotonic()
    load = os.getloadavg()[0]
    o = await insert_once(load_scenario("expedited"), out_dir=tmp, report=False)
    j = o.to_json()
    row = {
        "success": bool(j["success"] and j.get("inserted") and not j.get("dropped")),
        "stopped_in": j["stopped_in"],
        "fault": None if not j["fault"] else f"{j['fault']['kind']}: {j['fault']['error']}",
        "cycle_s": j["cycle_s"],
        "regrasp_s": j["regrasp_s"],
        "phases_s": {k: round(v, 3) for k, v in j["phases_s"].items()},
        "wall_s": round(time.monotonic() - t0, 1),
        "loadavg_1_at_start": round(load, 2),
    }
    row.update(record_figures(o.record))
    return row


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in runs if r["success"]]
    cyc = [r["cycle_s"] for r in ok if r["cycle_s"] is not None]
    reg = [r["regrasp_s"] for r in ok if r["regrasp_s"] is not None]
    phases = sorted({k for r in ok for k in r["phases_s"]})
    out: dict[str, Any] = {
        "runs": len(runs),
        "succeeded": len(ok),
        "cycle_goal_s": CYCLE_GOAL_S,
        "regrasp_goal_s": REGRASP_GOAL_S,
    }
    if cyc:
        out |= {
            "cycle_mean_s": round(statistics.fmean(cyc), 3),
            "cycle_max_s": round(max(cyc), 3),
            "cycle_pass": statistics.fmean(cyc) <= CYCLE_GOAL_S,
        }
    if reg:
        out |= {
            "regrasp_mean_s": round(statistics.fmean(reg), 3),
            "regrasp_max_s": round(max(reg), 3),
            "regrasp_pass": max(reg) <= REGRASP_GOAL_S,
        }
    out["phase_mean_s"] = {
        k: round(statistics.fmean(r["phases_s"][k] for r in ok if k in r["phases_s"]), 3)
        for k in phases
    }
    out["peak_force_max_n"] = {
        k: max(r["peak_force_n"].get(k, 0.0) for r in ok) for k in phases if ok
    }
    return out


async def bench(n: int) -> list[dict[str, Any]]:
    runs = []
    with tempfile.TemporaryDirectory(prefix="bench-expedited-") as tmp:
        for i in range(n):
            try:
                row = await one_run(Path(tmp))
            except Exception as exc:  # one broken run is a figure too
                row = {"success": False, "error": f"{type(exc).__name__}: {exc}"}
            print(
                f"run {i + 1}/{n}: success {row['success']} cycle {row.get('cycle_s')} "
                f"regrasp {row.get('regrasp_s')}",
                file=sys.stderr,
            )
            runs.append(row)
    return runs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=5, help="runs (default 5)")
    args = ap.parse_args()
    runs = asyncio.run(bench(args.n))
    results = {"machine": machine(), "summary": summarise(runs), "runs": runs}
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")
    print(json.dumps(results["summary"], indent=2))


if __name__ == "__main__":
    main()
