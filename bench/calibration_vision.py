"""``sdi calibrate camera`` then ``hand-eye`` on ``sdi sim --perturb SEED`` for several seeds,
against the hidden truth and issue 15's figures: fx, fy within 0.5 %, cx, cy within 2 px;
the camera's mount within 1 mm and 0.2 deg; each calibration under 3 minutes.

Each seed: a child ``sdi sim --perturb SEED --truth-out``; the arm jogged so the camera sees
the board (the operator's part, ``tests/doubles/operator.py``); the camera calibration run in
this process as ``sdi calibrate camera --yes --write`` runs it, its intrinsics written to the
cell file, then the hand-eye on that file. Per seed and overall (the worst seed) to
``bench/results/calibration_vision.json``. Run through ``bench/calibration.py --procedure
vision`` or alone: ``.venv/bin/python bench/calibration_vision.py [--seeds 1 2 3 4 5]``.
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

from doubles.operator import (  # noqa: E402
    CAMERA_GOALS,
    HAND_EYE_GOALS,
    camera_errors,
    hand_eye_errors,
    jog_over_board,
)

from bench._machine import machine  # noqa: E402
from sdi_hw.calibration import camera, hand_eye  # noqa: E402
from sdi_hw.calibration.cell_file import update_cell_file  # noqa: E402
from sdi_hw.calibration.motion import always_yes  # noqa: E402
from sdi_hw.calibration.views import ViewOptions  # noqa: E402
from sdi_hw.config.cell import load_cell_config  # noqa: E402
from sdi_hw.fakes.cell_process import SimChild  # noqa: E402

RESULTS = ROOT / "bench" / "results" / "calibration_vision.json"
DURATION_GOAL_S = 180.0
#: Progress lines to stderr (``--verbose``).
VERBOSE = False
GOALS = {
    **CAMERA_GOALS,
    **HAND_EYE_GOALS,
    "camera_s": DURATION_GOAL_S,
    "hand_eye_s": DURATION_GOAL_S,
}


async def one_seed(
    seed: int, cam_opts: ViewOptions, he_opts: ViewOptions, scenario: str
) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="sdi-bench-camcal-") as tmp:
        truth_path = Path(tmp) / "truth.json"
        out_dir = Path(tmp) / "calibrations"
        extra = ["--perturb", str(seed), "--truth-out", str(truth_path)]
        async with SimChild(scenario, workdir=tmp, extra_args=extra) as sim:
            await jog_over_board(sim.config_path, sim.endpoints["board_view"])
            t0 = time.monotonic()
            cfg = load_cell_config(sim.config_path)
            cam = await camera.calibrate_camera(cfg, cam_opts, always_yes, out_dir, _quiet)
            t1 = time.monotonic()
            update_cell_file(sim.config_path, cam.file_updates())
            cfg = load_cell_config(sim.config_path)
            he = await hand_eye.calibrate_hand_eye(cfg, he_opts, always_yes, out_dir, _quiet)
            t2 = time.monotonic()
        truth = json.loads(truth_path.read_text())
    cam_json, he_json = cam.fit.to_json(), he.fit.to_json()
    err = {
        **camera_errors(cam_json["camera"], truth["camera"]),
        **hand_eye_errors(he_json["cam_in_flange"], truth["cam_in_flange"]),
        "camera_s": t1 - t0,
        "hand_eye_s": t2 - t1,
    }
    return {
        "seed": seed,
        "truth": {"camera": truth["camera"], "cam_in_flange": truth["cam_in_flange"]},
        "result": {"camera": cam_json["camera"], "cam_in_flange": he_json["cam_in_flange"]},
        "errors": err,
        "met": {k: err[k] <= GOALS[k] for k in GOALS},
        "residuals": {"camera": cam_json["residuals"], "hand_eye": he_json["residuals"]},
        "hand_eye_method": he_json["method"],
        "hand_eye_methods": he_json["methods"],
        "views_dropped": {"camera": len(cam.fit.dropped), "hand_eye": len(he.fit.dropped)},
    }


def _said(row: dict[str, Any]) -> dict[str, Any]:
    """``row``, its errors printed on one line of stderr."""
    e = row["errors"]
    print(
        f"seed {row['seed']}: f {100 * e['focal_rel']:.3f} %, c {e['principal_px']:.2f} px, "
        f"mount {e['position_mm']:.3f} mm / {e['rotation_deg']:.4f} deg; "
        f"{e['camera_s']:.0f} s + {e['hand_eye_s']:.0f} s",
        file=sys.stderr,
        flush=True,
    )
    return row


def _quiet(message: str) -> None:
    if VERBOSE:
        print(f"{time.monotonic():.1f} {message}", file=sys.stderr, flush=True)


async def main_async(args: argparse.Namespace) -> dict[str, Any]:
    cam_opts = ViewOptions(**{**vars(camera.DEFAULT_OPTIONS), "views": args.camera_views})
    he_opts = ViewOptions(**{**vars(hand_eye.DEFAULT_OPTIONS), "views": args.hand_eye_views})
    rows = [_said(await one_seed(seed, cam_opts, he_opts, args.scenario)) for seed in args.seeds]
    worst = {k: max(r["errors"][k] for r in rows) for k in GOALS}
    return {
        "benchmark": "calibration_vision",
        "procedures": ["camera", "hand-eye"],
        "machine": machine(),
        "options": {"camera": vars(cam_opts), "hand_eye": vars(he_opts)},
        "scenario": args.scenario,
        "goals": GOALS,
        "worst": worst,
        "met": {k: worst[k] <= GOALS[k] for k in GOALS},
        "seeds": rows,
    }


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--camera-views", type=int, default=camera.DEFAULT_OPTIONS.views)
    p.add_argument("--hand-eye-views", type=int, default=hand_eye.DEFAULT_OPTIONS.views)
    p.add_argument("--verbose", action="store_true", help="the procedures' progress, timed")


def main(args: argparse.Namespace | None = None) -> int:
    if args is None:
        p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
        p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
        p.add_argument("--scenario", default="card")
        add_arguments(p)
        args = p.parse_args()
    global VERBOSE
    VERBOSE = args.verbose
    result = asyncio.run(main_async(args))
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result["worst"]), flush=True)
    return 0 if all(result["met"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
