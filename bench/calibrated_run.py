"""Issue 15's end-to-end figure: on a perturbed simulated cell the nominal cell file fails an
insertion that the calibrated file makes.

Each seed, two fresh ``sdi sim --perturb SEED`` cells with the same hidden truth. On the first,
``sdi run --config`` with the nominal file that ``sdi sim`` writes. On the second, every
procedure in the order of docs/calibration.md (``sdi calibrate ft``, ``camera``,
``hand-eye``, ``tcp``, ``gripper``, each as a script runs it: ``--yes --write --json``, the
arm jogged first where an operator would leave it), then, the arm jogged back up to where the
cell started it, ``sdi run --config`` with the file they wrote. For each run: success, the
ending, and contact G's position error from the world (where the part's lower tip first
touched the hole: along the floor from G and across the plane, mm). ``--nominal-only`` runs
the first half alone, to pick seeds where the nominal file fails. JSON to
``bench/results/calibrated_run.json``. Real time: run it alone.

Run: ``.venv/bin/python bench/calibrated_run.py --seeds 1 2 [--nominal-only]``
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from calibration_cli import calibrate_cli, sdi_cli  # noqa: E402
from doubles.operator import jog_home, jog_over_board, jog_to_table, tcp_pose_now  # noqa: E402

from bench._machine import machine  # noqa: E402
from sdi_hw.fakes.cell_process import SimChild  # noqa: E402

RESULTS = ROOT / "bench" / "results" / "calibrated_run.json"
#: Each procedure's and the run's bound (the procedures take 1-3 minutes each here).
CALIBRATE_TIMEOUT_S = 420.0
RUN_TIMEOUT_S = 400.0
#: The order of docs/calibration.md, and what the operator does before each.
PROCEDURES = ("ft", "camera", "hand-eye", "tcp", "gripper")


def progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


async def sdi_run(cfg_path: Path, out_dir: Path) -> dict[str, Any]:
    """``sdi run --config FILE --json`` as a child: its summary (or the failure to get one)."""
    args = ("run", "--config", str(cfg_path), "--json", "--out", str(out_dir))
    code, out, err = await sdi_cli(*args, timeout_s=RUN_TIMEOUT_S)
    lines = out.splitlines()
    summary = json.loads(lines[-1]) if lines else None
    return {"exit_code": code, "summary": summary, "stderr_tail": err[-800:]}


async def world_flags(control: dict[str, Any]) -> dict[str, Any]:
    """The simulated cell's ground truth now, through its control channel (bench only)."""
    reader, writer = await asyncio.open_connection(control["host"], control["port"])
    try:
        writer.write(b'{"cmd": "world"}\n')
        await writer.drain()
        reply = json.loads(await asyncio.wait_for(reader.readline(), 10.0))
    finally:
        writer.close()
    return dict(reply["world"])


def outcome(run: dict[str, Any], final: dict[str, Any] | None) -> dict[str, Any]:
    """The figures of one run: the executive's ending and the world's view of it."""
    s = run["summary"] or {}
    world = (final or {}).get("world", {})
    return {
        "exit_code": run["exit_code"],
        "success": bool(s.get("success")) and bool(world.get("part_inserted")),
        "state": s.get("state"),
        "stopped_in": s.get("stopped_in"),
        "fault": s.get("fault"),
        "part_inserted": world.get("part_inserted"),
        "cause": world.get("cause"),
        "contact_g_mm": world.get("first_touch_mm"),
        "stderr_tail": None if run["exit_code"] == 0 else run["stderr_tail"],
    }


async def nominal(seed: int, scenario: str) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="sdi-bench-calrun-") as tmp:
        async with SimChild(scenario, workdir=tmp, extra_args=["--perturb", str(seed)]) as sim:
            run = await sdi_run(sim.config_path, Path(tmp) / "runs")
        return outcome(run, sim.final)


async def calibrated(seed: int, scenario: str) -> dict[str, Any]:
    durations: dict[str, float] = {}
    after: dict[str, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory(prefix="sdi-bench-calrun-") as tmp:
        async with SimChild(scenario, workdir=tmp, extra_args=["--perturb", str(seed)]) as sim:
            cfg = sim.config_path
            home = await tcp_pose_now(cfg)  # where the simulated cell starts the arm
            for name in PROCEDURES:
                if name == "camera":
                    await jog_over_board(cfg, sim.endpoints["board_view"])
                elif name == "tcp":
                    await jog_to_table(cfg)
                t0 = time.monotonic()
                args = (name, "--config", str(cfg), "--yes", "--write", "--json")
                code, result, err = await calibrate_cli(*args, timeout_s=CALIBRATE_TIMEOUT_S)
                durations[name] = round(time.monotonic() - t0, 1)
                if code != 0 or result is None or not result.get("written"):
                    raise RuntimeError(f"sdi calibrate {name} failed ({code}): {err[-1500:]}")
                after[name] = await world_flags(sim.endpoints["control"])
                progress(
                    f"  seed {seed}: calibrate {name} written ({durations[name]:.0f} s), "
                    f"part {'moved' if after[name]['part_dropped'] else 'in its holder'}"
                )
            await jog_home(cfg, home)
            after["jog_home"] = await world_flags(sim.endpoints["control"])
            run = await sdi_run(cfg, Path(tmp) / "runs")
        # The world after each procedure: the part still in its holder ("part_dropped" false).
        return {**outcome(run, sim.final), "calibrate_s": durations, "world_after": after}


def line(label: str, r: dict[str, Any]) -> str:
    g = r["contact_g_mm"]
    at_g = "never touched" if g is None else f"contact G at x {g[0]:+.2f} mm, y {g[1]:+.2f} mm"
    ok = "inserted" if r["success"] else f"failed ({r['state']} in {r['stopped_in']})"
    return f"{label}: {ok}, {at_g}"


async def main_async(args: argparse.Namespace) -> dict[str, Any]:
    rows = []
    for seed in args.seeds:
        progress(f"seed {seed}: the nominal file")
        row: dict[str, Any] = {"seed": seed, "nominal": await nominal(seed, args.scenario)}
        progress(line(f"seed {seed} nominal", row["nominal"]))
        if not args.nominal_only:
            progress(f"seed {seed}: calibrating ({', '.join(PROCEDURES)}), then the run")
            row["calibrated"] = await calibrated(seed, args.scenario)
            progress(line(f"seed {seed} calibrated", row["calibrated"]))
        rows.append(row)
    shown = [
        r["seed"]
        for r in rows
        if not r["nominal"]["success"] and r.get("calibrated", {}).get("success")
    ]
    return {
        "benchmark": "calibrated_run",
        "machine": machine(),
        "scenario": args.scenario,
        "procedures": list(PROCEDURES),
        "goal": "a seed where the nominal file fails and the calibrated one inserts",
        "seeds_nominal_fails_calibrated_inserts": shown,
        "met": bool(shown),
        "seeds": rows,
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    p.add_argument("--scenario", default="card")
    p.add_argument("--nominal-only", action="store_true")
    p.add_argument("--out", type=Path, default=RESULTS)
    args = p.parse_args()
    result = asyncio.run(main_async(args))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({"met": result["met"], "out": str(args.out)}))
    return 0 if result["met"] or args.nominal_only else 1


if __name__ == "__main__":
    sys.exit(main())
