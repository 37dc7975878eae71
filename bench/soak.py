"""Soak: N consecutive insertions through one long-lived ``sdi service --sim`` (issue 16 item 7).

One service process (its simulated cell a child, rebuilt for every run as the part is put
back), this bench as the operator: ``start``, wait for the run's end, next. After each run
(and once before the first) it samples, from ``/proc``, the service's resident memory, open
file descriptors and OS threads, and from the service's ``status`` its asyncio tasks and
Python threads; the simulated cell's child the same from ``/proc``. Then, per metric, a
least-squares line over the cycles after the warm-up: the slope per 100 cycles (absolute and
as a % of the mean), its standard error and the residuals' spread (the noise), and ``flat``
when the slope is within two standard errors of zero or below 1 % of the mean per 100
cycles (issue 16's figure for RSS and fds). Success rate: runs ending ``done``.

Run: ``.venv/bin/python bench/soak.py -n 100`` (about 25 s a cycle on the shared 2-core VM:
~45 min); writes ``bench/results/soak.json`` and ``soak.png`` (the four metrics over the
cycles) and prints the README's table. ``-n 5`` tries the bench itself.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
from _machine import machine  # noqa: E402
from service import Bench  # noqa: E402

from sdi_hw.service import protocol as p  # noqa: E402
from sdi_hw.service.errors import ErrorReply  # noqa: E402

RESULTS = ROOT / "bench" / "results"
SCENARIO = "expedited"
#: One run, the simulated cell's rebuild included, must end within this (s).
RUN_TIMEOUT_S = 300.0
#: Pause between two refused starts (s).
REFUSED_RETRY_S = 2.0
#: After a run's end, let its tasks and the child's start-up settle before sampling (s).
SETTLE_S = 2.0
#: Cycles left out of the fits (first imports, caches, the first MuJoCo build).
WARMUP = 3
METRICS = ("rss_mb", "fds", "threads", "tasks")
TITLES = {
    "rss_mb": "resident memory (MB)",
    "fds": "open file descriptors",
    "threads": "threads",
    "tasks": "asyncio tasks",
}
FLAT_PCT = 1.0


def proc_sample(pid: int | None) -> dict[str, float] | None:
    """RSS (MB), open fds and OS threads of ``pid`` from /proc; None if it is gone."""
    if pid is None:
        return None
    try:
        fields = dict(
            line.split(":", 1) for line in Path(f"/proc/{pid}/status").read_text().splitlines()
        )
        fds = len(os.listdir(f"/proc/{pid}/fd"))
    except (FileNotFoundError, ProcessLookupError):
        return None
    return {
        "rss_mb": round(int(fields["VmRSS"].split()[0]) / 1024, 2),
        "fds": fds,
        "threads": int(fields["Threads"]),
        "fd_kinds": fd_kinds(pid),
    }


def fd_kinds(pid: int) -> dict[str, int]:
    """Open fds by kind (socket, pipe, anon_inode:[eventpoll], /dev/pts, a file's folder)."""
    kinds: dict[str, int] = {}
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        kind = target.split(":[", 1)[0] if ":[" in target else str(Path(target).parent)
        if target.startswith("anon_inode:"):
            kind = target
        kinds[kind] = kinds.get(kind, 0) + 1
    return dict(sorted(kinds.items()))


def children(pid: int) -> list[int]:
    """The live child processes of ``pid`` (by their parent in /proc/N/stat)."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except (FileNotFoundError, ProcessLookupError):
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
            out.append(int(entry))
    return out


def fit(ys: list[float]) -> dict[str, Any]:
    """Slope per 100 cycles with its standard error, the residuals' spread, and flat or not."""
    y = np.asarray(ys, dtype=float)
    n = len(y)
    mean = float(np.mean(y)) if n else 0.0
    if n < 3:
        return {"n": n, "mean": round(mean, 3), "slope_per_100": None, "flat": None}
    x = np.arange(n, dtype=float)
    slope, icpt = np.polyfit(x, y, 1)
    resid = y - (slope * x + icpt)
    noise = float(np.std(resid, ddof=2))
    se = noise / float(np.sqrt(np.sum((x - x.mean()) ** 2)))
    per_100 = 100 * float(slope)
    pct = 100 * per_100 / mean if mean else 0.0
    return {
        "n": n,
        "mean": round(mean, 3),
        "first": ys[0],
        "last": ys[-1],
        "slope_per_100": round(per_100, 4),
        "slope_pct_per_100": round(pct, 3),
        "slope_se_per_100": round(100 * se, 4),
        "noise_sd": round(noise, 4),
        "flat": bool(abs(slope) <= 2 * se or abs(pct) < FLAT_PCT),
    }


class Soak(Bench):
    """Bench's service handling (start, all up, status, stop), runs one after another."""

    def sample(self, cycle: int, status: Any, run: dict[str, Any] | None) -> dict[str, Any]:
        assert self.proc is not None
        row: dict[str, Any] = {"cycle": cycle, "t": round(time.monotonic(), 3)}
        row["service"] = proc_sample(self.proc.pid) or {}
        row["service"]["tasks"] = status.service.tasks
        row["service"]["py_threads"] = status.service.threads
        kids = children(self.proc.pid)
        row["children"] = len(kids)
        row["sim"] = proc_sample(kids[0]) if kids else None
        row["run"] = run
        return row

    async def begin(self) -> str:
        """``start`` until it is taken (a device of the rebuilt cell may not be up yet: each
        refusal noted); its run id. ``ErrorReply`` after ``RUN_TIMEOUT_S`` of refusals."""
        assert self.client is not None
        deadline = time.monotonic() + RUN_TIMEOUT_S
        while True:
            try:
                reply = await self.client.request(p.Start())
                return str(reply["run_id"])
            except ErrorReply as exc:
                self.faults.append(f"start refused: {exc.reason}")
                if time.monotonic() > deadline:
                    raise
                await asyncio.sleep(REFUSED_RETRY_S)

    async def one(self) -> dict[str, Any]:
        """Start a run and wait for its end: its id, ending, time and reason."""
        assert self.client is not None
        t0 = time.monotonic()
        try:
            run_id = await self.begin()
            async with asyncio.timeout(RUN_TIMEOUT_S):
                run = await self.client.wait_for_end(run_id)
        except (ErrorReply, TimeoutError) as exc:
            self.faults.append(f"cycle lost: {type(exc).__name__}: {exc}")
            return {
                "id": None,
                "state": "not started" if isinstance(exc, ErrorReply) else "timed out",
                "success": False,
                "elapsed_s": None,
                "wall_s": round(time.monotonic() - t0, 2),
                "stopped_in": None,
                "reason": str(exc),
            }
        return {
            "id": run_id,
            "state": run.state,
            "success": run.state == "done",
            "elapsed_s": round(run.elapsed_s, 2),
            "wall_s": round(time.monotonic() - t0, 2),
            "stopped_in": run.stopped_in,
            "reason": run.reason,
        }

    async def soak(self, n: int, save: Callable[[list[dict[str, Any]]], None]) -> None:
        """``n`` cycles, ``save(rows)`` after each (an interrupted soak keeps its rows)."""
        rows: list[dict[str, Any]] = []
        await asyncio.sleep(SETTLE_S)
        rows.append(self.sample(0, await self.status(timed=False), None))
        for cycle in range(1, n + 1):
            run = await self.one()
            await asyncio.sleep(SETTLE_S)
            rows.append(self.sample(cycle, await self.status(timed=False), run))
            save(rows)
            s = rows[-1]["service"]
            print(
                f"cycle {cycle}/{n}: {run['state']} in {run['wall_s']} s · service "
                f"{s.get('rss_mb')} MB, {s.get('fds')} fds, {s.get('threads')} threads, "
                f"{s['tasks']} tasks",
                file=sys.stderr,
                flush=True,
            )


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    runs = [r["run"] for r in rows if r["run"] is not None]
    ok = sum(r["success"] for r in runs)
    used = [r for r in rows if r["cycle"] > WARMUP] if len(rows) > WARMUP + 3 else rows
    service = {m: fit([r["service"][m] for r in used if m in r["service"]]) for m in METRICS}
    sim = {
        m: fit([r["sim"][m] for r in used if r["sim"] is not None]) for m in METRICS if m != "tasks"
    }
    return {
        "cycles": len(runs),
        "done": ok,
        "success_rate": round(ok / len(runs), 4) if runs else None,
        "endings": sorted({r["state"] for r in runs}),
        "failures": [r for r in runs if not r["success"]],
        "wall_s_mean": round(float(np.mean([r["wall_s"] for r in runs])), 2) if runs else None,
        "fit_from_cycle": used[0]["cycle"] if used else None,
        "service": service,
        "sim_child": sim,
        "service_flat": all(f["flat"] in (True, None) for f in service.values()),
    }


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    cycles = [r["cycle"] for r in rows]
    for ax, m in zip(axes.flat, METRICS, strict=True):
        ax.plot(cycles, [r["service"].get(m) for r in rows], "o-", ms=3, label="service")
        if m != "tasks":
            sim = [r["sim"][m] if r["sim"] else np.nan for r in rows]
            ax.plot(cycles, sim, "s--", ms=3, alpha=0.7, label="simulated cell (child)")
        ax.set_title(TITLES[m])
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("cycle (insertions)")
    axes[0][0].legend(fontsize=8)
    runs = [r["run"] for r in rows if r["run"]]
    ok = sum(r["success"] for r in runs)
    fig.suptitle(f"sdi service --sim soak: {len(runs)} expedited-card insertions, {ok} done")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def table(summary: dict[str, Any]) -> str:
    lines = [
        "| metric | mean | slope per 100 cycles (± s.e.) | noise (sd) | flat |",
        "|---|---|---|---|---|",
    ]
    for who in ("service", "sim_child"):
        for m, f in summary[who].items():
            if f["slope_per_100"] is None:
                continue
            lines.append(
                f"| {who} {m} | {f['mean']} | {f['slope_per_100']:+} "
                f"({f['slope_pct_per_100']:+} %) ± {f['slope_se_per_100']} | {f['noise_sd']} | "
                f"{'yes' if f['flat'] else 'NO'} |"
            )
    return "\n".join(lines)


async def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("-n", type=int, default=100, help="insertions (default 100)")
    ap.add_argument("--out", type=Path, default=RESULTS / "soak.json")
    args = ap.parse_args()
    t0 = time.monotonic()
    notes: list[str] = []

    def save(rows: list[dict[str, Any]]) -> None:
        summary = summarize(rows)
        result = {
            "machine": machine(),
            "scenario": SCENARIO,
            "command": f"bench/soak.py -n {args.n}",
            "complete": len(rows) == args.n + 1,
            "wall_s": round(time.monotonic() - t0, 1),
            "settle_s": SETTLE_S,
            "warmup_cycles": WARMUP,
            "summary": summary,
            "notes": notes,
            "rows": rows,
        }
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1) + "\n")
        plot(rows, args.out.with_suffix(".png"))

    with tempfile.TemporaryDirectory(prefix="sdi-soak-") as tmp:
        bench = Soak(Path(tmp))
        bench.faults = notes
        try:
            await bench.start()
            await bench.soak(args.n, save)
        finally:
            await bench.stop()
    result = json.loads(args.out.read_text())
    summary = result["summary"]
    print(
        f"{summary['done']}/{summary['cycles']} done ({summary['success_rate']}), "
        f"{result['wall_s']:.0f} s; {args.out}"
    )
    print(table(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(asyncio.run(main()))
