"""``sdi calibrate ft`` on ``sdi sim --perturb SEED`` for several seeds, against the hidden
truth and issue 15's figures: bias within 0.3 N and 0.01 N·m, payload mass within 3 %, centre
of mass within 3 mm, each calibration under 3 minutes.

Each seed: a child ``sdi sim --perturb SEED --truth-out`` (the drivers meet it on the wire),
the procedure run in this process as ``sdi calibrate ft --yes`` runs it, its result compared
with the truth file (which the procedure never reads). Per seed and overall (the worst seed)
to ``bench/results/calibration.json``. Real time: run it alone.

Run: ``.venv/bin/python bench/calibration.py [--seeds 1 2 3 4 5] [--poses 8]``;
``--procedure vision``: ``sdi calibrate camera`` and ``hand-eye`` instead
(``bench/calibration_vision.py``, ``bench/results/calibration_vision.json``).

``--procedure touch``: ``sdi calibrate tcp`` and then (with the TCP written to the cell file)
``sdi calibrate gripper`` on each seed, against TCP within 0.3 mm and the stroke line within
0.2 mm over the whole stroke, each under 3 minutes (``bench/results/calibration_touch.json``).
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

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import calibration_vision
from bench._machine import machine
from sdi_hw.calibration.ft import FTOptions, calibrate_ft
from sdi_hw.calibration.motion import always_yes
from sdi_hw.config.cell import load_cell_config
from sdi_hw.fakes.cell_process import SimChild

RESULTS = Path(__file__).parent / "results" / "calibration.json"
GOALS = {
    "bias_force_n": 0.3,
    "bias_torque_nm": 0.01,
    "payload_rel": 0.03,
    "cog_m": 0.003,
    "duration_s": 180.0,
}


def errors(got: dict[str, Any], truth: dict[str, Any]) -> dict[str, float]:
    """The result's errors against the truth, in the figures' terms."""
    db = np.subtract(got["bias"], truth["bias"])
    return {
        "bias_force_n": float(np.abs(db[:3]).max()),
        "bias_torque_nm": float(np.abs(db[3:]).max()),
        "payload_rel": abs(got["payload_kg"] / truth["payload_kg"] - 1),
        "cog_m": float(np.linalg.norm(np.subtract(got["cog_m"], truth["cog_m"]))),
    }


async def one_seed(seed: int, opts: FTOptions, scenario: str) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="sdi-bench-cal-") as tmp:
        truth_path = Path(tmp) / "truth.json"
        extra = ["--perturb", str(seed), "--truth-out", str(truth_path)]
        async with SimChild(scenario, workdir=tmp, extra_args=extra) as sim:
            cfg = load_cell_config(sim.config_path)
            t0 = time.monotonic()
            cal = await calibrate_ft(
                cfg, opts, always_yes, Path(tmp) / "calibrations", lambda m: None
            )
            duration = time.monotonic() - t0
        truth = json.loads(truth_path.read_text())["ft300"]
    fit: dict[str, Any] = cal.fit.to_json()
    got = fit["ft300"]
    err = {**errors(got, truth), "duration_s": duration}
    return {
        "seed": seed,
        "truth": truth,
        "result": got,
        "errors": err,
        "met": {k: err[k] <= GOALS[k] for k in GOALS},
        "residual_rms": {
            "force_n": fit["residuals"]["force_rms_n"],
            "torque_nm": fit["residuals"]["torque_rms_nm"],
        },
        "poses_dropped": len(cal.fit.dropped),
    }


async def main_async(args: argparse.Namespace) -> dict[str, Any]:
    opts = FTOptions(poses=args.poses, samples=args.samples)
    rows = []
    for seed in args.seeds:
        row = await one_seed(seed, opts, args.scenario)
        e = row["errors"]
        print(
            f"seed {seed}: bias {e['bias_force_n']:.3f} N / {e['bias_torque_nm']:.4f} N·m, "
            f"mass {100 * e['payload_rel']:.2f} %, cog {1000 * e['cog_m']:.2f} mm, "
            f"{e['duration_s']:.0f} s",
            file=sys.stderr,
            flush=True,
        )
        rows.append(row)
    worst = {k: max(r["errors"][k] for r in rows) for k in GOALS}
    return {
        "benchmark": "calibration",
        "procedure": "ft",
        "machine": machine(),
        "options": {"poses": opts.poses, "samples": opts.samples, "tilt_deg": opts.tilt_deg},
        "scenario": args.scenario,
        "goals": GOALS,
        "worst": worst,
        "met": {k: worst[k] <= GOALS[k] for k in GOALS},
        "seeds": rows,
    }


TOUCH_GOALS = {"tcp_m": 0.0003, "stroke_mm": 0.2, "tcp_s": 180.0, "gripper_s": 180.0}


async def one_seed_touch(seed: int, scenario: str) -> dict[str, Any]:
    """``tcp`` then ``gripper`` on one perturbed cell, against its truth."""
    from doubles.operator import jog_to_table

    from sdi_hw.calibration.cell_file import update_cell_file
    from sdi_hw.calibration.gripper import GripperOptions, calibrate_gripper, opening_error_mm
    from sdi_hw.calibration.tcp import TCPOptions, calibrate_tcp

    with tempfile.TemporaryDirectory(prefix="sdi-bench-cal-") as tmp:
        truth_path = Path(tmp) / "truth.json"
        extra = ["--perturb", str(seed), "--truth-out", str(truth_path)]
        async with SimChild(scenario, workdir=tmp, extra_args=extra) as sim:
            await jog_to_table(sim.config_path)
            cfg = load_cell_config(sim.config_path)
            out = Path(tmp) / "calibrations"
            t0 = time.monotonic()
            tcp = await calibrate_tcp(cfg, TCPOptions(), always_yes, out, lambda m: None)
            t1 = time.monotonic()
            update_cell_file(sim.config_path, tcp.file_updates())
            cfg = load_cell_config(sim.config_path)
            grip = await calibrate_gripper(cfg, GripperOptions(), always_yes, out, lambda m: None)
            t2 = time.monotonic()
        truth = json.loads(truth_path.read_text())
    spec = cfg.gripper.model_spec
    g = truth["gripper"]
    err = {
        "tcp_m": float(np.linalg.norm(np.subtract(tcp.fit.tcp_m, truth["tcp_m"]))),
        "stroke_mm": opening_error_mm(
            grip.line, g["open_mm"], g["mm_per_count"], spec.open_count, spec.closed_count
        ),
        "tcp_s": t1 - t0,
        "gripper_s": t2 - t1,
    }
    return {
        "seed": seed,
        "truth": {"tcp_m": truth["tcp_m"], "gripper": g},
        "result": {"tcp_m": list(tcp.fit.tcp_m), **grip.line.to_json()["gripper"]},
        "errors": err,
        "met": {k: err[k] <= TOUCH_GOALS[k] for k in TOUCH_GOALS},
        "residual_rms_mm": {
            "tcp": tcp.fit.to_json()["residuals"]["rms_mm"],
            "gripper_touches": grip.touch_fit.to_json()["residuals"]["rms_mm"],
        },
    }


async def main_touch(args: argparse.Namespace) -> dict[str, Any]:
    rows = [await _touch_row(seed, args.scenario) for seed in args.seeds]
    worst = {k: max(r["errors"][k] for r in rows) for k in TOUCH_GOALS}
    met = {k: worst[k] <= TOUCH_GOALS[k] for k in TOUCH_GOALS}
    head = {"benchmark": "calibration", "procedure": "tcp+gripper", "machine": machine()}
    return {**head, "scenario": args.scenario, "goals": TOUCH_GOALS, "worst": worst,
            "met": met, "seeds": rows}  # fmt: skip


async def _touch_row(seed: int, scenario: str) -> dict[str, Any]:
    row = await one_seed_touch(seed, scenario)
    e = row["errors"]
    line = f"seed {seed}: TCP {1000 * e['tcp_m']:.3f} mm, stroke {e['stroke_mm']:.3f} mm"
    print(f"{line}, {e['tcp_s']:.0f} s + {e['gripper_s']:.0f} s", file=sys.stderr, flush=True)
    return row


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--procedure", choices=("ft", "touch", "vision"), default="ft")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    p.add_argument("--poses", type=int, default=8)
    p.add_argument("--samples", type=int, default=100)
    p.add_argument("--scenario", default="card")
    p.add_argument("--out", type=Path, default=RESULTS)
    calibration_vision.add_arguments(p)
    args = p.parse_args()
    if args.procedure == "vision":
        return calibration_vision.main(args)
    if args.procedure == "touch":
        if args.out == RESULTS:
            args.out = RESULTS.with_name("calibration_touch.json")
        result = asyncio.run(main_touch(args))
    else:
        result = asyncio.run(main_async(args))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result["worst"]), flush=True)
    return 0 if all(result["met"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
