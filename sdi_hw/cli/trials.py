"""``sdi trials``: N insertions of one scenario on the simulated cell, each with its own draw of
sensing noise, positioning error and friction, and a success table in the shape of Table I.

Each trial starts a fresh simulated cell (``sdi sim`` with the drawn variation) and runs the
same code as ``sdi run``. A trial succeeds when the executive reaches ``done`` and the world
says the part lies inserted (and was not dropped). The bounds are stated in ``docs/run.md``.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sdi_hw.cli.output import emit_json, progress
from sdi_hw.cli.run import insert_once
from sdi_hw.config import load_scenario, scenario_names
from sdi_hw.errors import SdiError

HELP = "run N insertions with randomised noise, positioning error and friction; Table I"

#: Bounds of the draws (uniform unless said): FT 300 noise ×[0.5, 3]; webcam noise σ in
#: [0.5, 3] grey levels; part holder and hole each displaced up to ±3 mm in x and y (the
#: camera must find them); each friction coefficient of the world ×[0.8, 1.2] of the
#: scenario's (the planner keeps the nominal values).
FT_NOISE_SCALE = (0.5, 3.0)
CAMERA_NOISE = (0.5, 3.0)
OFFSET_MM = 3.0
FRICTION_SCALE = (0.8, 1.2)

#: The paper's Table I (/work/shared/paper): successes of 20 trials and the average regrasp
#: time (s, ψ = 0 → 90° − ε1), per scenario.
PAPER: dict[str, dict[str, Any]] = {
    "card": {"successes": 19, "of": 20, "regrasp_s": 24.0},
    "frame": {"successes": 20, "of": 20, "regrasp_s": 26.0},
    "battery": {"successes": 20, "of": 20, "regrasp_s": 22.0},
    "lego": {"successes": 17, "of": 20, "regrasp_s": 13.0},
    "lid": {"successes": 20, "of": 20, "regrasp_s": 28.0},
    "drycell": {"successes": 18, "of": 20, "regrasp_s": 14.0},
    "vertical": {"successes": 20, "of": 20, "regrasp_s": 19.0},
    "expedited": {"successes": 20, "of": 20, "regrasp_s": 2.5},
}


@dataclass(frozen=True)
class Draw:
    """One trial's variation, as ``sdi sim`` options."""

    ft_noise_scale: float
    camera_noise: float
    part_offset_mm: tuple[float, float]
    hole_offset_mm: tuple[float, float]
    friction_scale: tuple[float, float, float]
    seed: int

    def sim_args(self) -> list[str]:
        return [
            "--ft-noise-scale",
            f"{self.ft_noise_scale:.4f}",
            "--camera-noise",
            f"{self.camera_noise:.4f}",
            "--part-offset-mm",
            *(f"{v:.4f}" for v in self.part_offset_mm),
            "--hole-offset-mm",
            *(f"{v:.4f}" for v in self.hole_offset_mm),
            "--friction-scale",
            *(f"{v:.4f}" for v in self.friction_scale),
            "--seed",
            str(self.seed),
        ]


def draw(rng: np.random.Generator) -> Draw:
    """One draw within the stated bounds."""

    def u(lo: float, hi: float) -> float:
        return float(rng.uniform(lo, hi))

    return Draw(
        ft_noise_scale=u(*FT_NOISE_SCALE),
        camera_noise=u(*CAMERA_NOISE),
        part_offset_mm=(u(-OFFSET_MM, OFFSET_MM), u(-OFFSET_MM, OFFSET_MM)),
        hole_offset_mm=(u(-OFFSET_MM, OFFSET_MM), u(-OFFSET_MM, OFFSET_MM)),
        friction_scale=(u(*FRICTION_SCALE), u(*FRICTION_SCALE), u(*FRICTION_SCALE)),
        seed=int(rng.integers(1, 2**31 - 1)),
    )


async def run_trials(name: str, n: int, seed: int, out_dir: Path) -> dict[str, Any]:
    sc = load_scenario(name)
    rng = np.random.default_rng(seed)
    trials: list[dict[str, Any]] = []
    for i in range(n):
        d = draw(rng)
        progress(f"trial {i + 1}/{n} ({name})")
        try:
            o = await insert_once(sc, out_dir=out_dir, sim_args=d.sim_args(), report=False)
        except (SdiError, OSError, TimeoutError) as exc:  # a failed trial is a result
            trials.append(
                {"trial": i + 1, "success": False, "error": f"{type(exc).__name__}: {exc}"}
            )
            continue
        j = o.to_json()
        ok = bool(j["success"] and j.get("inserted") and not j.get("dropped"))
        trials.append(
            {
                "trial": i + 1,
                "success": ok,
                "state": j["state"],
                "stopped_in": j["stopped_in"],
                "fault": None if not j["fault"] else f"{j['fault']['kind']}: {j['fault']['error']}",
                "inserted": j.get("inserted"),
                "regrasp_s": j["regrasp_s"],
                "cycle_s": j["cycle_s"],
                "record": j["record"],
                "draw": d.__dict__,
            }
        )
    regrasps = [t["regrasp_s"] for t in trials if t.get("regrasp_s")]
    paper = PAPER.get(name, {})
    return {
        "scenario": name,
        "n": n,
        "seed": seed,
        "successes": sum(t["success"] for t in trials),
        "regrasp_s_median": statistics.median(regrasps) if regrasps else None,
        "paper": paper,
        "trials": trials,
    }


def table(rows: list[dict[str, Any]]) -> str:
    """Table I's shape: scenario, successes/N, regrasp time; the paper's beside ours."""
    head = f"{'scenario':<10} {'ours':>7} {'regrasp':>9}   {'paper':>7} {'regrasp':>9}"
    lines = [head, "-" * len(head)]
    for r in rows:
        p = r["paper"]
        reg = "-" if r["regrasp_s_median"] is None else f"{r['regrasp_s_median']:.1f} s"
        preg = f"{p['regrasp_s']:.1f} s" if p else "-"
        pok = f"{p['successes']}/{p['of']}" if p else "-"
        lines.append(
            f"{r['scenario']:<10} {r['successes']:>3}/{r['n']:<3} {reg:>9}   {pok:>7} {preg:>9}"
        )
    return "\n".join(lines)


def add_arguments(p: argparse.ArgumentParser, name: str = "trials") -> None:
    p.add_argument("--scenario", default="card", help="a Table I row, or 'all'")
    p.add_argument("-n", type=int, default=5, help="trials per scenario (default 5)")
    p.add_argument("--seed", type=int, default=1, help="seed of the draws (default 1)")
    p.add_argument("--out", help="folder for the run records (default: a temporary one)")
    p.add_argument("--json", action="store_true", help="print the results as one JSON object")


def run(args: argparse.Namespace) -> int:
    names = scenario_names() if args.scenario == "all" else [args.scenario]
    for nm in names:
        load_scenario(nm)  # a wrong name is a ConfigError before anything starts
    if args.n < 1:
        raise SystemExit("sdi trials: error: -n must be at least 1")

    async def all_rows(out: Path) -> list[dict[str, Any]]:
        return [await run_trials(nm, args.n, args.seed, out) for nm in names]

    if args.out:
        rows = asyncio.run(all_rows(Path(args.out)))
    else:
        with tempfile.TemporaryDirectory(prefix="sdi-trials-") as tmp:
            rows = asyncio.run(all_rows(Path(tmp)))
    if args.json:
        emit_json({"bounds": bounds(), "scenarios": rows})
    else:
        print(table(rows), flush=True)
    return 0


def bounds() -> dict[str, Any]:
    return {
        "ft_noise_scale": FT_NOISE_SCALE,
        "camera_noise_grey": CAMERA_NOISE,
        "offset_mm": [-OFFSET_MM, OFFSET_MM],
        "friction_scale": FRICTION_SCALE,
    }
