"""``sdi trials``: N insertions of one scenario on the simulated cell, each with its own draw of
sensing noise, positioning error and friction, and a success table in the shape of Table I.

Each trial starts a fresh simulated cell (``sdi sim`` with the drawn variation) and runs the
same code as ``sdi run``; ``--jobs`` runs several at once, each in its own worker process (a
run's drivers keep a 500 Hz stream: two should not share one event loop), and ``--scheduler``
hands them to a Dask cluster's workers instead (``trial_pool``). A trial succeeds
when the executive reaches ``done`` and the world says the part lies inserted (and was not
dropped); an ``unverified`` run is a failure, and where the executive's verdict (``done``:
inserted, ``unverified``: not) and the world's disagree the trial carries a ``defect``, counted
per scenario and overall. The bounds are stated in ``docs/run.md``.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import tempfile
from collections.abc import Awaitable, Callable
from concurrent.futures import as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sdi_hw import event_loop
from sdi_hw.cli.insertion import RunOutcome, insert_once
from sdi_hw.cli.trial_pool import trial_pool
from sdi_hw.config import load_scenario, scenario_names
from sdi_hw.errors import SdiError
from sdi_hw.output import emit_json, progress
from sdi_hw.threads import share_gil_for_realtime

HELP = "run N insertions with randomised noise, positioning error and friction; Table I"

#: Bounds of the draws (uniform unless said): FT 300 noise ×[0.5, 3]; webcam noise σ in
#: [0.5, 3] grey levels; part holder and hole each displaced up to ±3 mm in x and y (the
#: camera must find them); each friction coefficient of the world ×[0.8, 1.2] of the
#: scenario's (the planner keeps the nominal values).
FT_NOISE_SCALE = (0.5, 3.0)
CAMERA_NOISE = (0.5, 3.0)
OFFSET_MM = 3.0
FRICTION_SCALE = (0.8, 1.2)
#: Off the plane (docs/run.md, each with its source): the arm's positioning error, a
#: constant offset per trial and each move's own error, each axis within ± 0.05 mm, together
#: within the paper's ± 0.1 mm (Section V-D: the UR10's repeatability, the manufacturer's);
#: where the part stands in its holder's play, two fractions in [-1, 1] of what the jaws'
#: 0.8 mm clearance allows (``fakes.world.scene.part_play``: ± 0.4 mm across its thickness and
#: ± 0.8 mm / width of yaw, 1.1° for the card). The hole across the plane is base y of the
#: hole's offset above (both hole orientations); the two pads' friction differ through their
#: own factors of ``FRICTION_SCALE``.
ARM_OFFSET_MM = 0.05
ARM_MOVE_MM = 0.05
PART_PLAY = 1.0
#: The issue's goal for all scenarios together (the paper: 154/160 = 96 %).
GOAL_RATE = 0.96
#: A trial that has not ended after this long (s; a trial takes about a minute) is stopped and
#: counted failed: one trial that hung in its teardown (session 13) held a whole row.
TRIAL_TIMEOUT_S = 600.0
#: A trial is void when its simulated cell fell behind real time by more than this (s): the
#: fake controller's longest late cycle, or the FT 300 fake's longest gap between frames. A
#: real controller misses no 2 ms cycle; 0.2 s is 100 of them, two and a half times the
#: longest stall of a trial that ran at load 2-3 beside another (Table I on 06bcde2:
#: 0.08 s), and the rate at which the executive's own watch of the stream starts to act on
#: the simulated cell (``SHARED_HOST``: FT 300 0.3 s, RTDE 0.5 s). A void trial is the host's
#: result, not the stack's: counted and reported, and kept out of the rate either way.
VOID_STALL_S = 0.2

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
#: The paper's lego hole had no side walls (Section V-C): its row stands beside ``lego_open``.
PAPER["lego_open"] = PAPER["lego"]
#: ... and the dry cell pushed in force mode beside its own row.
PAPER["drycell_force"] = PAPER["drycell"]


@dataclass(frozen=True)
class Draw:
    """One trial's variation, as ``sdi sim`` options."""

    ft_noise_scale: float
    camera_noise: float
    part_offset_mm: tuple[float, float]
    hole_offset_mm: tuple[float, float]
    friction_scale: tuple[float, float, float]
    seed: int
    arm_offset_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    arm_move_mm: float = 0.0
    part_play: tuple[float, float] = (0.0, 0.0)

    def sim_args(self) -> list[str]:
        return [
            *off_plane_args(self),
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
        # Drawn after the rest, so the draws above are those of the same seed before these.
        arm_offset_mm=(
            u(-ARM_OFFSET_MM, ARM_OFFSET_MM),
            u(-ARM_OFFSET_MM, ARM_OFFSET_MM),
            u(-ARM_OFFSET_MM, ARM_OFFSET_MM),
        ),
        arm_move_mm=ARM_MOVE_MM,
        part_play=(u(-PART_PLAY, PART_PLAY), u(-PART_PLAY, PART_PLAY)),
    )


def off_plane_args(d: Draw) -> list[str]:
    """The off-plane draws as ``sdi sim`` options."""
    return [
        "--arm-offset-mm",
        *(f"{v:.5f}" for v in d.arm_offset_mm),
        "--arm-move-mm",
        f"{d.arm_move_mm:.5f}",
        "--part-play",
        *(f"{v:.4f}" for v in d.part_play),
    ]


def trial_draw(seed: int, index: int) -> Draw:
    """Trial ``index``'s draw: seeded by (seed, index), so a trial is the same whatever order
    or worker it runs in, and one trial can be rerun alone."""
    return draw(np.random.default_rng([seed, index]))


def verdict_defect(state: str, world_inserted: bool) -> str | None:
    """The executive's verdict against the world's, or None where they agree (or the executive
    made none: a fault or an abort claims nothing of the part's end)."""
    if state == "done" and not world_inserted:
        return "the executive ended done; the world says the part is not in its pocket"
    if state == "unverified" and world_inserted:
        return "the executive ended unverified; the world says the part lies in its pocket"
    return None


def void_reason(host: dict[str, Any] | None) -> str | None:
    """Why a trial's simulated cell did not keep real time (``VOID_STALL_S``), or None."""
    if not host:
        return None
    late = [
        (float(host.get("ur_longest_stall_s") or 0.0), "the fake controller stalled"),
        (float(host.get("ft300_longest_gap_s") or 0.0), "the FT 300 fake's stream paused"),
    ]
    worst, what = max(late)
    if worst <= VOID_STALL_S:
        return None
    return f"{what} {worst * 1e3:.0f} ms (bound {VOID_STALL_S * 1e3:.0f} ms)"


def trial_result(index: int, d: Draw, o: Any) -> dict[str, Any]:
    """One trial's row from ``insert_once``'s outcome: success needs the executive's ``done``
    and the world's word that the part lies inserted and was not dropped (the world's verdict,
    ``SimCell.final_report`` through ``RunOutcome.to_json``); an ``unverified`` run is a
    failure, and a verdict of the executive's that the world contradicts is a ``defect``."""
    j = o.to_json()
    world = bool(j.get("inserted") and not j.get("dropped"))
    ok = bool(j["success"] and world)
    verdict = j.get("verdict") or {}
    return {
        "trial": index + 1,
        "success": ok,
        "state": j["state"],
        "stopped_in": j["stopped_in"],
        "fault": None if not j["fault"] else f"{j['fault']['kind']}: {j['fault']['error']}",
        "unverified": verdict.get("reason") if j["state"] == "unverified" else None,
        "world_inserted": world,
        "defect": verdict_defect(j["state"], world),
        "inserted": j.get("inserted"),
        "regrasp_s": j["regrasp_s"],
        "cycle_s": j["cycle_s"],
        "record": j["record"],
        "draw": asdict(d),
        # The simulated cell's own word, for finding out why: how well it kept real time on
        # this host, and (a failed trial) its arm's last events (a protective stop's cause).
        "host": (o.sim or {}).get("host"),
        "void": void_reason((o.sim or {}).get("host")),
        "arm_events": None if ok else (o.sim or {}).get("ur_events", [])[-8:],
        "arm_error": (o.sim or {}).get("arm_error"),
        # The world's physical cause of a failure and its events' times (fakes/world/causes.py).
        "cause": None if ok else ((o.sim or {}).get("world") or {}).get("cause"),
        "cause_events": ((o.sim or {}).get("world") or {}).get("events"),
    }


def run_one(name: str, seed: int, index: int, out_dir: str) -> dict[str, Any]:
    """One trial from start to end (its own event loop: a worker process runs it)."""
    share_gil_for_realtime()  # a worker process is a fresh interpreter
    d = trial_draw(seed, index)
    sc = load_scenario(name)
    try:
        o = event_loop.run(
            _bounded(insert_once(sc, out_dir=Path(out_dir), sim_args=d.sim_args(), report=False))
        )
    except (SdiError, OSError, TimeoutError) as exc:  # a failed trial is a result
        return {
            "trial": index + 1,
            "success": False,
            "error": f"{type(exc).__name__}: {exc}",
            "draw": asdict(d),
        }
    return trial_result(index, d, o)


async def _bounded(run: Awaitable[RunOutcome]) -> RunOutcome:
    try:
        async with asyncio.timeout(TRIAL_TIMEOUT_S):
            return await run
    except TimeoutError:
        raise TimeoutError(f"the trial did not end within {TRIAL_TIMEOUT_S:g} s") from None


#: What runs one trial: ``run_one``'s signature (a test's stand-in takes its place).
TrialRunner = Callable[[str, int, int, str], dict[str, Any]]


def run_trials(
    name: str,
    n: int,
    seed: int,
    out_dir: Path,
    jobs: int = 1,
    scheduler: str | None = None,
    runner: TrialRunner = run_one,
) -> dict[str, Any]:
    """N trials of one scenario, ``jobs`` at a time (each in its own process, with its own
    simulated cell) or on a Dask cluster's workers (``scheduler``: ``trial_pool``), and the
    scenario's row of the table."""
    trials: list[dict[str, Any]] = []
    with trial_pool(jobs, scheduler) as pool:
        futures = {pool.submit(runner, name, seed, i, str(out_dir)): i for i in range(n)}
        for k, fut in enumerate(as_completed(futures), 1):
            t = fut.result()
            trials.append(t)
            verdict = _ended(t)
            if t.get("void"):
                verdict = f"VOID ({t['void']}; it {verdict})"
            if t.get("defect"):
                verdict += f" -- DEFECT: {t['defect']}"
            progress(f"{name}: trial {t['trial']} ({k}/{n} done): {verdict}")
    trials.sort(key=lambda t: t["trial"])
    return summarise(name, n, seed, trials)


def _ended(t: dict[str, Any]) -> str:
    return "inserted" if t["success"] else why(t)


def why(t: dict[str, Any]) -> str:
    """A failed trial's cause in a few words."""
    if t.get("unverified"):
        return f"unverified: {t['unverified']}"
    return str(t.get("fault") or t.get("error") or t.get("state"))


def summarise(name: str, n: int, seed: int, trials: list[dict[str, Any]]) -> dict[str, Any]:
    """One scenario's row: ``n`` counts only trials that kept real time (``void`` the others,
    listed in ``voided`` with what they ended in), ``n_run`` every trial run."""
    voided = [t for t in trials if t.get("void")]
    kept = [t for t in trials if not t.get("void")]
    regrasps = [t["regrasp_s"] for t in kept if t.get("success") and t.get("regrasp_s")]
    cycles = [t["cycle_s"] for t in kept if t.get("success") and t.get("cycle_s")]
    return {
        "scenario": name,
        "n": n - len(voided),
        "n_run": n,
        "void": len(voided),
        "voided": [{"trial": t["trial"], "void": t["void"], "ended": _ended(t)} for t in voided],
        "seed": seed,
        "successes": sum(t["success"] for t in kept),
        "regrasp_s_median": statistics.median(regrasps) if regrasps else None,
        "regrasp_s_mean": statistics.fmean(regrasps) if regrasps else None,
        "cycle_s_mean": statistics.fmean(cycles) if cycles else None,
        "unverified": sum(t.get("state") == "unverified" for t in kept),
        "failures": [
            {"trial": t["trial"], "why": why(t), "cause": t.get("cause")}
            for t in kept
            if not t["success"]
        ],
        # The executive's verdict contradicted by the world's (``verdict_defect``).
        "defects": [
            {"trial": t["trial"], "defect": t["defect"]} for t in trials if t.get("defect")
        ],
        "paper": PAPER.get(name, {}),
        "trials": trials,
    }


def overall(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """All scenarios together, beside the paper's 154/160."""
    ok, n = sum(r["successes"] for r in rows), sum(r["n"] for r in rows)
    p_ok = sum(r["paper"]["successes"] for r in rows if r["paper"])
    p_n = sum(r["paper"]["of"] for r in rows if r["paper"])
    return {
        "successes": ok,
        "n": n,
        "rate": ok / n if n else None,
        "unverified": sum(r.get("unverified", 0) for r in rows),
        "defects": sum(len(r.get("defects", [])) for r in rows),
        "void": sum(r.get("void", 0) for r in rows),
        "goal_rate": GOAL_RATE,
        "paper": {"successes": p_ok, "of": p_n},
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
    if len(rows) > 1:
        o = overall(rows)
        lines.append("-" * len(head))
        ours = f"{o['successes']}/{o['n']}"
        paper = f"{o['paper']['successes']}/{o['paper']['of']}"
        lines.append(f"{'overall':<10} {ours:>7} {'':>9}   {paper:>7}")
    o = overall(rows)
    lines.append(
        f"verified end: {o['unverified']} unverified, {o['defects']} defect(s) "
        "(the executive's verdict against the world's)"
    )
    if o["void"]:
        lines.append(
            f"void: {o['void']} trial(s) whose simulated cell fell behind real time "
            f"(> {VOID_STALL_S * 1e3:.0f} ms), not counted above"
        )
    for r in rows:
        for v in r.get("voided", []):
            lines.append(f"  {r['scenario']} trial {v['trial']}: VOID: {v['void']} ({v['ended']})")
        for f in r.get("failures", []):
            cause = f" [{f['cause']}]" if f.get("cause") else ""
            lines.append(f"  {r['scenario']} trial {f['trial']}: {f['why']}{cause}")
        for f in r.get("defects", []):
            lines.append(f"  {r['scenario']} trial {f['trial']}: DEFECT: {f['defect']}")
    return "\n".join(lines)


def add_arguments(p: argparse.ArgumentParser, name: str = "trials") -> None:
    p.add_argument("--scenario", default="card", help="a Table I row, or 'all'")
    p.add_argument("-n", type=int, default=5, help="trials per scenario (default 5)")
    p.add_argument("--seed", type=int, default=1, help="seed of the draws (default 1)")
    p.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="trials at a time, each with its own cell (default 1; a trial takes about a core)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the trials on a Dask distributed cluster (tcp://HOST:8786; the 'cluster' "
        "extra; workers with --nthreads 1, one per two cores) instead of --jobs here",
    )
    p.add_argument("--out", help="folder for the run records (default: a temporary one)")
    p.add_argument("--json", action="store_true", help="print the results as one JSON object")


def run(args: argparse.Namespace) -> int:
    names = scenario_names() if args.scenario == "all" else [args.scenario]
    for nm in names:
        load_scenario(nm)  # a wrong name is a ConfigError before anything starts
    if args.n < 1:
        raise SystemExit("sdi trials: error: -n must be at least 1")
    if args.jobs < 1:
        raise SystemExit("sdi trials: error: --jobs must be at least 1")

    def all_rows(out: Path) -> list[dict[str, Any]]:
        return [run_trials(nm, args.n, args.seed, out, args.jobs, args.scheduler) for nm in names]

    if args.out:
        rows = all_rows(Path(args.out))
    else:
        with tempfile.TemporaryDirectory(prefix="sdi-trials-") as tmp:
            rows = all_rows(Path(tmp))
    if args.json:
        emit_json({"bounds": bounds(), "scenarios": rows, "overall": overall(rows)})
    else:
        print(table(rows), flush=True)
    return 0


def bounds() -> dict[str, Any]:
    return {
        "ft_noise_scale": FT_NOISE_SCALE,
        "camera_noise_grey": CAMERA_NOISE,
        "offset_mm": [-OFFSET_MM, OFFSET_MM],
        "friction_scale": FRICTION_SCALE,
        "arm_offset_mm": [-ARM_OFFSET_MM, ARM_OFFSET_MM],
        "arm_move_mm": [-ARM_MOVE_MM, ARM_MOVE_MM],
        "part_play": [-PART_PLAY, PART_PLAY],
        "sources": {
            "arm_offset_mm + arm_move_mm": "the paper's ± 0.1 mm (Section V-D; UR10 repeatability)",
            "part_play": "the holder's 0.8 mm jaw clearance (fakes/world/scene.py)",
            "hole across the plane": "offset_mm in base y (the camera must find it)",
            "friction_scale": "per pad and G: the paper's friction values are approximate",
        },
    }
