"""Figures of ``sdi run`` on the simulated cell (a child ``sdi sim``, the real drivers).

Sections (each merged into ``bench/results/run_abort.json``; ``--only NAME`` runs one):

- ``abort``: operator key ``a`` (prompt_toolkit pipe input into the console, as a terminal
  would deliver it) in moving states, ``r`` to retry between them → the fake controller's
  ``decel_start`` (its event log, system monotonic clock). Goal: within 50 ms.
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
from sdi_hw.cli.run import insert_once
from sdi_hw.cli.trials import PAPER, run_trials
from sdi_hw.config import load_scenario, scenario_names

RESULTS = Path(__file__).parent / "results" / "run_abort.json"
ABORT_GOAL_S = 0.050
#: States to abort in (the arm moving in each); the run ends after the last.
ABORT_STATES = ("grasp", "approach", "contact_g", "regrasp")
MOVING_M_S = 0.002
STEP_TIMEOUT_S = 90.0
EXPEDITED_CYCLE_GOAL_S = 7.0
EXPEDITED_REGRASP_GOAL_S = 2.5


async def _until(ex: Any, cond: Any, timeout_s: float = STEP_TIMEOUT_S) -> None:
    await ex.raw_devices.arm.arm.rtde.wait_for(lambda _s: bool(cond()), timeout_s)


async def bench_abort(tmp: Path) -> dict[str, Any]:
    presses: list[tuple[str, float]] = []
    with create_pipe_input() as inp:

        async def operator(ex: Any) -> None:
            arm = ex.raw_devices.arm.arm
            for i, state in enumerate(ABORT_STATES):
                await _until(
                    ex,
                    lambda st=state: (
                        ex.state == st and float(np.linalg.norm(arm.tcp_speed()[:3])) > MOVING_M_S
                    ),
                )
                presses.append((state, time.monotonic()))
                inp.send_text("a")
                await _until(ex, lambda: ex.state == "aborted")
                inp.send_text("r" if i < len(ABORT_STATES) - 1 else "q")

        out = await insert_once(
            load_scenario("card"),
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
        rows.append({"state": state, "key_to_decel_ms": None if lat is None else lat * 1e3})
    lats = [r["key_to_decel_ms"] for r in rows if r["key_to_decel_ms"] is not None]
    return {
        "what": "key 'a' (console pipe input) → decel_start at the fake UR controller",
        "goal_ms": ABORT_GOAL_S * 1e3,
        "aborts": rows,
        "max_ms": max(lats) if lats else None,
        "median_ms": statistics.median(lats) if lats else None,
        "pass": bool(lats) and len(lats) == len(rows) and max(lats) <= ABORT_GOAL_S * 1e3,
        "run_ended": out.summary.state,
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


async def bench_trials(tmp: Path, n: int) -> dict[str, Any]:
    r = await run_trials("card", n, seed=1, out_dir=tmp)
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
            results["trials"] = asyncio.run(bench_trials(Path(tmp), args.trials_n))
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")
    print(json.dumps({k: v for k, v in results.items() if k != "scenarios"}, indent=2)[:3000])


if __name__ == "__main__":
    main()
