"""Table I on the simulated cell: ``sdi trials`` for every scenario, into one JSON.

Each scenario's row is merged into ``bench/results/trials.json`` as soon as its trials are
done (a long run that is stopped keeps the rows it finished; each row says its own n and
seed; rows of scenarios not run this time are kept), with the overall rate against
the goal (≥ 96 %, the paper's 154/160) recomputed from the rows present. The records live in
a temporary folder, except those of failed, void or defect trials, which are copied into
``--keep`` (default ``runs/bench-trials/``, kept out of git) so a failure can be read
afterwards (session 12's lid #11 defect could not be: its record was gone); each such trial's
row names its kept record.

Run: ``.venv/bin/python bench/trials.py [-n 20] [--jobs 2] [--seed 1] [--scenario NAME ...]
[--keep DIR]``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench._machine import machine
from sdi_hw.cli.trials import bounds, overall, run_trials, table
from sdi_hw.config import scenario_names, variant_names

RESULTS = Path(__file__).parent / "results" / "trials.json"
KEEP = Path(__file__).resolve().parents[1] / "runs" / "bench-trials"


def keep_record(t: dict[str, Any], keep: Path) -> str | None:
    """Copy a failed, void or defect trial's record (and its report, if any) into ``keep``;
    the copy's path, or None for a trial that passed cleanly or left no record."""
    rec = t.get("record")
    if not rec or (t.get("success") and not t.get("void") and not t.get("defect")):
        return None
    src = Path(rec)
    keep.mkdir(parents=True, exist_ok=True)
    for f in src.parent.glob(src.stem + ".*"):
        shutil.copy2(f, keep / f.name)
    return str(keep / src.name)


def save(rows: dict[str, dict[str, Any]], args: argparse.Namespace) -> None:
    # Table I's rows, then the variants (lego_open: the paper's hole without side walls).
    ordered = [rows[n] for n in (*scenario_names(), *variant_names()) if n in rows]
    out = {
        "what": "sdi trials per Table I scenario on the simulated cell (randomised draws)",
        "machine": machine(),
        "jobs": args.jobs,
        "seed": args.seed,
        "bounds": bounds(),
        "scenarios": ordered,
        "overall": overall(ordered),
        "table": table(ordered),
    }
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=2) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("-n", type=int, default=20)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--scenario", action="append", help="only these (default: all eight)")
    ap.add_argument("--keep", type=Path, default=KEEP, help="folder for failed trials' records")
    args = ap.parse_args()
    rows: dict[str, dict[str, Any]] = {}
    if RESULTS.exists():
        # Rows of earlier runs are kept (each row says its own n and seed); this run's
        # scenarios replace theirs.
        before = json.loads(RESULTS.read_text())
        rows = {r["scenario"]: r for r in before.get("scenarios", [])}
    with tempfile.TemporaryDirectory(prefix="bench-trials-") as tmp:
        for name in args.scenario or scenario_names():
            t0 = time.monotonic()
            r = run_trials(name, args.n, args.seed, Path(tmp), args.jobs)
            r["trials"] = [
                {**{k: v for k, v in t.items() if k != "record"}, "kept": keep_record(t, args.keep)}
                for t in r["trials"]
            ]
            r["wall_s"] = time.monotonic() - t0
            rows[name] = r
            save(rows, args)
            void = f" ({r['void']} void)" if r["void"] else ""
            print(
                f"{name}: {r['successes']}/{r['n']}{void} in {r['wall_s']:.0f} s", file=sys.stderr
            )
    print(json.loads(RESULTS.read_text())["table"])


if __name__ == "__main__":
    main()
