"""Real trials on a Dask distributed cluster beside ``--jobs``: the same seed, the same draws,
the same verdicts (issue #18 item 6).

A local cluster of two worker processes, one thread each (as ``docs/run.md`` tells a cluster
to be set up), runs N real trials of a scenario through ``sdi trials``' own path
(``run_trials(..., scheduler=ADDRESS)``: each worker imports ``sdi_hw`` and runs whole
insertions with their simulated cells); then the same N on ``--jobs 2``. The draws must be
equal trial by trial. The verdicts are real-time runs, so a trial that differs is reported,
not hidden; a void trial (the host's) is left out of the comparison.

Run: ``.venv/bin/python bench/cluster_trials.py [-n 4] [--scenario expedited] [--seed 5]``;
writes ``bench/results/cluster_trials.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench._machine import machine
from sdi_hw.cli.trials import run_trials

RESULTS = Path(__file__).parent / "results" / "cluster_trials.json"


def _row(r: dict[str, Any], wall_s: float) -> dict[str, Any]:
    return {
        "successes": r["successes"],
        "n": r["n"],
        "void": r.get("void", 0),
        "wall_s": round(wall_s, 1),
        "trials": [
            {k: t.get(k) for k in ("trial", "success", "state", "fault", "cause", "void")}
            for t in r["trials"]
        ],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-n", type=int, default=4)
    ap.add_argument("--scenario", default="expedited")
    ap.add_argument("--seed", type=int, default=5)
    args = ap.parse_args()
    from distributed import LocalCluster

    out: dict[str, Any] = {"what": __doc__.split("\n\n")[0], "machine": machine()}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.monotonic()
        with LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster:
            there = run_trials(
                args.scenario, args.n, args.seed, Path(tmp), scheduler=cluster.scheduler_address
            )
        t1 = time.monotonic()
        here = run_trials(args.scenario, args.n, args.seed, Path(tmp), jobs=2)
        t2 = time.monotonic()
    pairs = list(zip(there["trials"], here["trials"], strict=True))
    kept = [(a, b) for a, b in pairs if not a.get("void") and not b.get("void")]
    out |= {
        "scenario": args.scenario,
        "n": args.n,
        "seed": args.seed,
        "cluster": _row(there, t1 - t0),
        "jobs": _row(here, t2 - t1),
        "same_draws": all(a["draw"] == b["draw"] for a, b in pairs),
        "verdicts_compared": len(kept),
        "verdicts_differ": [a["trial"] for a, b in kept if a["success"] != b["success"]],
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps({k: out[k] for k in ("same_draws", "verdicts_compared", "verdicts_differ")}))
    return 0 if out["same_draws"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
