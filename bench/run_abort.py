"""Figures of ``sdi run`` on the simulated cell (a child ``sdi sim``, the real drivers).

Sections (each merged into ``bench/results/run_abort.json``; ``--only NAME`` runs one):

- ``abort``: operator key ``a`` (prompt_toolkit pipe input into the console, as a terminal
  would deliver it) in every state of the procedure with the arm moving, ``r`` to retry
  between them where a retry resumes → the fake controller's ``decel_start`` (its event log,
  system monotonic clock). Goal: within 50 ms; the run record readable after each run.
- ``scenarios``: one insertion of each Table I scenario: which succeed (executive ``done`` and
  the world says inserted), where the others stop; the expedited card's cycle (contact G →
  release) and regrasp against the paper's 7 s / 2.5 s.
- ``trials``: ``sdi trials`` (randomised noise, positioning error, friction) for the card,
  ``--trials-n`` each (default 3: each trial is a full run of ~75 s on this machine).

Run: ``.venv/bin/python bench/run_abort.py [--only abort|scenarios|trials] [--trials-n N]``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from prompt_toolkit.input import create_pipe_input

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench._machine import machine
from sdi_hw.cli.insertion import insert_once
from sdi_hw.cli.trials import PAPER, run_trials
from sdi_hw.config import load_scenario, scenario_names
from sdi_hw.record.reader import read_record

RESULTS = Path(__file__).parent / "results" / "run_abort.json"
ABORT_GOAL_S = 0.050
#: Runs, and the states to abort in (the arm moving in each), ``r`` between them: every
#: state of the procedure once. A retry resumes only up to the first tilt (the grasp made at
#: δ0 still holds there); from the regrasp on, the run ends at the abort, so each of those
#: states gets a run of its own (the expedited card where its phase is long enough to catch).
ABORT_RUNS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("card", ("locate_part", "grasp", "locate_hole", "approach", "contact_g", "tilt", "regrasp")),
    ("expedited", ("tilt2",)),
    ("card", ("tuck",)),
    ("expedited", ("release",)),
)
#: States whose motion is a servo stream: moving counts only once the state's own stream is
#: under way (the previous phase's last move may still be settling as the state begins).
STREAMED = frozenset({"tilt", "regrasp", "tilt2", "tuck"})
STREAM_UNDER_WAY_S = 0.1
MOVING_M_S = 0.002
STEP_TIMEOUT_S = 90.0
EXPEDITED_CYCLE_GOAL_S = 7.0
EXPEDITED_REGRASP_GOAL_S = 2.5


async def _until(ex: Any, cond: Any, timeout_s: float = STEP_TIMEOUT_S) -> None:
    await ex.raw_devices.arm.arm.rtde.wait_for(lambda _s: bool(cond()), timeout_s)


def _moving_in(ex: Any, state: str) -> bool:
    if ex.state != state:
        return False
    if state in STREAMED:
        p = ex.proc.progress
        if len(p.seg_t) < 2 or time.monotonic() - p.seg_t0 < STREAM_UNDER_WAY_S:
            return False
    return float(np.linalg.norm(ex.raw_devices.arm.arm.tcp_speed()[:3])) > MOVING_M_S


async def abort_run(tmp: Path, scenario: str, states: tuple[str, ...]) -> list[dict[str, Any]]:
    """One run with key presses in ``states``; each press's latency to ``decel_start``."""
    presses: list[tuple[str, float]] = []
    with create_pipe_input() as inp:

        async def operator(ex: Any) -> None:
            for i, state in enumerate(states):
                await _until(ex, lambda st=state: _moving_in(ex, st))
                presses.append((state, time.monotonic()))
                inp.send_text("a")
                await _until(ex, lambda: ex.state == "aborted")
                inp.send_text("r" if i < len(states) - 1 else "q")

        out = await insert_once(
            load_scenario(scenario),
            out_dir=tmp,
            interactive=True,
            inp=inp,
            on_executive=operator,
            report=False,
        )
    assert out.sim is not None
    decels = [e["t"] for e in out.sim["ur_events"] if e["kind"] == "decel_start"]
    rows = []
    for state, t in presses:
        after = [d for d in decels if d >= t]
        lat = (after[0] - t) if after else None
        rows.append(
            {
                "scenario": scenario,
                "state": state,
                "key_to_decel_ms": None if lat is None else lat * 1e3,
                "run_ended": out.summary.state,
                "record_complete": read_record(out.record).complete,
            }
        )
    return rows


async def bench_abort(tmp: Path) -> dict[str, Any]:
    rows: list[dict[str, Any]] = []
    for scenario, states in ABORT_RUNS:
        rows += await abort_run(tmp, scenario, states)
    lats = [r["key_to_decel_ms"] for r in rows if r["key_to_decel_ms"] is not None]
    return {
        "what": "key 'a' (console pipe input) → decel_start at the fake UR controller",
        "goal_ms": ABORT_GOAL_S * 1e3,
        "aborts": rows,
        "max_ms": max(lats) if lats else None,
        "median_ms": statistics.median(lats) if lats else None,
        "records_readable": all(r["record_complete"] for r in rows),
        "pass": bool(lats) and len(lats) == len(rows) and max(lats) <= ABORT_GOAL_S * 1e3,
    }


async def bench_scenarios(
    tmp: Path, only: list[str] | None = None, before: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Every scenario, or ``only`` these (the other rows kept from ``before``)."""
    rows: dict[str, Any] = dict((before or {}).get("scenarios", {})) if only else {}
    for name in only or scenario_names():
        t0 = time.monotonic()
        try:
            o = await insert_once(load_scenario(name), out_dir=tmp, report=False)
        except Exception as exc:
            rows[name] = {"success": False, "error": f"{type(exc).__name__}: {exc}"}
            continue
        j = o.to_json()
        rows[name] = {
            "success": bool(j["success"] and j.get("inserted") and not j.get("dropped")),
            "state": j["state"],
            "stopped_in": j["stopped_in"],
            "fault": None if not j["fault"] else f"{j['fault']['kind']}: {j['fault']['error']}",
            "inserted": j.get("inserted"),
            "dropped": j.get("dropped"),
            "cycle_s": j["cycle_s"],
            "regrasp_s": j["regrasp_s"],
            "phases_s": j["phases_s"],
            "wall_s": time.monotonic() - t0,
            "paper_regrasp_s": PAPER[name]["regrasp_s"] if name in PAPER else None,
        }
        print(name, rows[name]["success"], rows[name]["stopped_in"], file=sys.stderr)
    ex = rows.get("expedited", {})
    cyc, reg = ex.get("cycle_s"), ex.get("regrasp_s")
    return {
        "scenarios": rows,
        "succeeded": [n for n, r in rows.items() if r.get("success")],
        "expedited": {
            "cycle_s": cyc,
            "cycle_goal_s": EXPEDITED_CYCLE_GOAL_S,
            "cycle_pass": cyc is not None and cyc <= EXPEDITED_CYCLE_GOAL_S,
            "regrasp_s": reg,
            "regrasp_goal_s": EXPEDITED_REGRASP_GOAL_S,
            "regrasp_pass": reg is not None and reg <= EXPEDITED_REGRASP_GOAL_S,
        },
    }


def bench_trials(tmp: Path, n: int) -> dict[str, Any]:
    r = run_trials("card", n, seed=1, out_dir=tmp)
    r["trials"] = [{k: v for k, v in t.items() if k != "record"} for t in r["trials"]]
    return r


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", choices=("abort", "scenarios", "trials"))
    ap.add_argument("--trials-n", type=int, default=3)
    ap.add_argument("--scenario", action="append", help="scenarios section: only these rows")
    args = ap.parse_args()
    results: dict[str, Any] = {}
    if RESULTS.exists():
        results = json.loads(RESULTS.read_text())
    results["machine"] = machine()
    with tempfile.TemporaryDirectory(prefix="bench-run-") as tmp:
        if args.only in (None, "abort"):
            results["abort"] = asyncio.run(bench_abort(Path(tmp)))
        if args.only in (None, "scenarios"):
            results["scenarios"] = asyncio.run(
                bench_scenarios(Path(tmp), args.scenario, results.get("scenarios"))
            )
        if args.only in (None, "trials"):
            results["trials"] = bench_trials(Path(tmp), args.trials_n)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")
    print(json.dumps({k: v for k, v in results.items() if k != "scenarios"}, indent=2)[:3000])


if __name__ == "__main__":
    main()
