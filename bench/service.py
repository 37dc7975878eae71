"""Figures of ``sdi service --sim`` driven from other processes (issue 14).

One service process (the simulated cell as its child, the real drivers, the executive), this
bench as the operators' terminals:

- ``abort``: the abort from another process, from the client's write of the request on the
  control socket to the fake UR controller's ``decel_start`` (its event log, the system's
  monotonic clock, read back from the simulated cell's ground truth the service keeps in
  ``<records>/sim/``): 7 states of the procedure (the arm moving in each; a retry between
  them where it resumes, a new run after the regrasp), three runs. Goal: p99 ≤ 10 ms.
- ``cli``: the same from ``sdi abort`` launched (Python's start-up included), one run.
- ``watchers``: the abort again with 10 ``sdi status --watch --json`` processes attached, two
  runs; goal: the latency changes by < 1 ms.
- ``status``: every ``status`` round trip this bench makes (20 Hz) while a run streams; goal
  ≤ 5 ms.
- ``idle``: the service's CPU time (``/proc/PID/stat``) over 20 s with every device connected
  and no run; goal ≤ 3 % of a core.

The expedited card (the shortest run); a run that faults on its own (a loaded host) is noted
and the next one started. Run: ``.venv/bin/python bench/service.py`` (~10 min); writes
``bench/results/service.json`` and prints the README's table. ``--quick``: one short run per
section, nothing written (to try the bench itself); ``--summarize``: the abort figures again
from the rows of the saved result. ``-n RUNS --only abort --out PATH``: only the abort
section (with the status round trips it makes), ``RUNS`` runs, to compare two commits back to
back.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
from _machine import machine  # noqa: E402

from sdi_hw.service import protocol as p  # noqa: E402
from sdi_hw.service.client import Client  # noqa: E402
from sdi_hw.service.errors import ErrorReply  # noqa: E402
from sdi_hw.service.status import RunInfo, Status  # noqa: E402

RESULTS = ROOT / "bench" / "results" / "service.json"
SCENARIO = "expedited"
#: Where to abort, in order, in one run: a retry resumes up to the tilt; the regrasp ends it.
SCHEDULE = ("locate_part", "grasp", "locate_hole", "approach", "contact_g", "tilt", "regrasp")
#: Streamed phases: abort once the phase's own stream is under way (not the last move's end).
STREAMED = frozenset({"tilt", "regrasp", "tilt2", "tuck"})
PHASES = (*SCHEDULE, "tilt2", "tuck", "release")
STREAM_UNDER_WAY_S = 0.15
POLL_S = 0.05
STEP_TIMEOUT_S = 120.0
WATCHERS = 10
IDLE_S = 20.0
#: A deceleration this long after the abort is not its (the arm stopped otherwise): none (s).
MATCH_S = 2.0
GOALS = {"abort_p99_ms": 10.0, "status_ms": 5.0, "watchers_delta_ms": 1.0, "idle_pct": 3.0}


def pct(xs: list[float], q: float) -> float | None:
    if not xs:
        return None
    s = sorted(xs)
    return s[min(len(s) - 1, max(0, round(q / 100 * (len(s) - 1))))]


def stats_ms(xs: list[float]) -> dict[str, Any]:
    return {
        "n": len(xs),
        "median": None if not xs else round(statistics.median(xs), 3),
        "p99": None if not xs else round(pct(xs, 99) or 0.0, 3),
        "max": None if not xs else round(max(xs), 3),
    }


class Bench:
    def __init__(
        self, folder: Path, schedule: tuple[str, ...] = SCHEDULE, rt_priority: int | None = None
    ) -> None:
        self.folder = folder
        self.schedule = schedule
        self.rt_priority = rt_priority
        self.sock = folder / "control.sock"
        self.proc: asyncio.subprocess.Process | None = None
        self.client: Client | None = None
        self.status_ms: list[float] = []
        self.aborts: list[dict[str, Any]] = []
        self.faults: list[str] = []
        self.wall = 0.0

    # --- the service ----------------------------------------------------------------------

    async def start(self) -> None:
        log = (self.folder / "service.log").open("wb")
        self.proc = await asyncio.create_subprocess_exec(
            *(sys.executable, "-m", "sdi_hw.cli.main", "service", "--sim", "--scenario"),
            SCENARIO,
            "--socket",
            str(self.sock),
            *([] if self.rt_priority is None else ["--rt-priority", str(self.rt_priority)]),
            cwd=self.folder,
            stdin=asyncio.subprocess.DEVNULL,
            stdout=asyncio.subprocess.DEVNULL,
            stderr=log,
        )
        log.close()
        async with asyncio.timeout(STEP_TIMEOUT_S):
            while not self.sock.exists():  # noqa: ASYNC110 - another process makes the file
                await asyncio.sleep(0.2)
            self.client = await Client.connect(self.sock)
        await self.all_up()

    async def all_up(self) -> None:
        """Until the service is ready with every device connected."""
        async with asyncio.timeout(STEP_TIMEOUT_S), await Client.connect(self.sock) as watching:
            async for status in watching.watch():
                if self._all_up(status):
                    return

    @staticmethod
    def _all_up(status: Status) -> bool:
        return status.service.state == "ready" and all(d.connected for d in status.cell.devices)

    async def stop(self) -> None:
        if self.client is not None:
            await self.client.close()
        if self.proc is not None and self.proc.returncode is None:
            self.proc.terminate()
            async with asyncio.timeout(60):
                await self.proc.wait()

    async def status(self, *, timed: bool = True) -> Status:
        assert self.client is not None
        t0 = time.perf_counter()
        status = await self.client.status()
        run = status.cell.run
        if timed and run is not None and run.state in PHASES:
            self.status_ms.append((time.perf_counter() - t0) * 1e3)
        return status

    async def until(self, cond: Any, what: str) -> RunInfo | None:
        """Poll ``status`` until the run meets ``cond``; None if it ended otherwise."""
        async with asyncio.timeout(STEP_TIMEOUT_S):
            while True:
                run = (await self.status()).cell.run
                if run is not None and cond(run):
                    return run
                if run is not None and run.ended and not cond(run):
                    if run.state != "aborted":
                        self.faults.append(
                            f"{run.id} {run.state} in {run.stopped_in}: {run.reason}"
                        )
                    return None
                await asyncio.sleep(POLL_S)

    # --- aborts ---------------------------------------------------------------------------

    async def moving_in(self, state: str) -> bool | None:
        """Until the run is in ``state`` with the arm moving (a streamed phase: its own stream
        under way): True; False when the run went past it; None when the run ended."""
        order = list(PHASES)
        async with asyncio.timeout(STEP_TIMEOUT_S):
            while True:
                run = (await self.status()).cell.run
                if run is None or run.ended:
                    if run is not None and run.state != "aborted":
                        self.faults.append(
                            f"{run.id} {run.state} in {run.stopped_in}: {run.reason}"
                        )
                    return None
                if run.state in order and order.index(run.state) > order.index(state):
                    return False
                if run.state == state and run.arm == "moving":
                    if state not in STREAMED:
                        return True
                    await asyncio.sleep(STREAM_UNDER_WAY_S)
                    again = (await self.status()).cell.run
                    if again is not None and again.state == state and again.arm == "moving":
                        return True
                await asyncio.sleep(POLL_S)

    async def abort_raw(self) -> tuple[float, bool, float]:
        """The abort request written on a connection of its own: the time of the write,
        whether it was taken, and the reply's time after the write (ms)."""
        reader, writer = await asyncio.open_unix_connection(str(self.sock))
        line = p.encode(p.Abort(reason="bench"))
        t, self.wall = time.monotonic(), time.time()
        writer.write(line)
        reply = p.decode_reply(await reader.readline())
        back = (time.monotonic() - t) * 1e3
        writer.close()
        await writer.wait_closed()
        return t, isinstance(reply, p.Ok), back

    async def abort_cli(self) -> tuple[float, bool, float]:
        t, self.wall = time.monotonic(), time.time()
        proc = await asyncio.create_subprocess_exec(
            *(sys.executable, "-m", "sdi_hw.cli.main", "abort", "--socket", str(self.sock)),
            stdout=asyncio.subprocess.DEVNULL,
            stderr=asyncio.subprocess.DEVNULL,
        )
        await proc.wait()
        return t, proc.returncode == 0, (time.monotonic() - t) * 1e3

    async def one_run(self, section: str, cli: bool = False) -> None:
        assert self.client is not None
        try:
            await self.client.request(p.Start())
        except ErrorReply as exc:  # a device of the rebuilt cell not up yet: once more
            self.faults.append(f"start refused: {exc.reason}")
            await self.all_up()
            await self.client.request(p.Start())
        for i, state in enumerate(self.schedule):
            there = await self.moving_in(state)
            if there is None:
                return  # the run ended (a fault: noted)
            if not there:
                continue  # the phase went by: the next one
            t, taken, back = await (self.abort_cli() if cli else self.abort_raw())
            self.aborts.append(
                {
                    "section": section,
                    "state": state,
                    "t": t,
                    "wall": self.wall,
                    "taken": taken,
                    "reply_ms": back,
                }
            )
            if await self.until(lambda r: r.state == "aborted", "aborted") is None:
                return
            if i < len(self.schedule) - 1:
                await asyncio.sleep(0.5)
                await self.until(lambda r: r.arm == "stopped", "at rest")
                try:
                    await self.client.request(p.Retry())
                except ErrorReply as exc:  # a device down for a moment (its reconnect): once more
                    self.faults.append(f"retry refused: {exc.reason}")
                    await self.all_up()
                    await self.client.request(p.Retry())
        run = (await self.status(timed=False)).cell.run
        if run is not None and not run.ended:  # the schedule is over, the run not: end it
            await self.abort_raw()

    async def watchers_attached(self, n: int) -> int:
        """Until ``n`` watchers are attached (other processes': asked, not awaited)."""
        async with asyncio.timeout(60):
            while True:
                attached = (await self.status(timed=False)).service.watchers
                if attached >= n:
                    return attached
                await asyncio.sleep(0.5)

    async def idle_cpu(self, seconds: float = IDLE_S) -> dict[str, Any]:
        assert self.proc is not None
        await asyncio.sleep(3.0)  # the links settled, the rates down
        tick = os.sysconf("SC_CLK_TCK")

        def cpu_s() -> float:
            fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / tick  # utime, stime

        c0, t0 = cpu_s(), time.monotonic()
        await asyncio.sleep(seconds)
        c1, t1 = cpu_s(), time.monotonic()
        devices = {d.name: d.connected for d in (await self.status(timed=False)).cell.devices}
        pct_core = 100 * (c1 - c0) / (t1 - t0)
        return {
            "seconds": round(t1 - t0, 1),
            "cpu_pct_of_a_core": round(pct_core, 2),
            "devices": devices,
        }


async def watchers(sock: Path, n: int) -> list[asyncio.subprocess.Process]:
    procs = []
    for _ in range(n):
        procs.append(
            await asyncio.create_subprocess_exec(
                *(sys.executable, "-m", "sdi_hw.cli.main", "status", "--watch", "--json"),
                "--socket",
                str(sock),
                stdout=asyncio.subprocess.DEVNULL,
                stderr=asyncio.subprocess.DEVNULL,
            )
        )
    return procs


def abort_reads(folder: Path) -> list[float]:
    """When the service read each abort request (its log line, wall clock, ms)."""
    out = []
    for line in (folder / "service.log").read_text(errors="replace").splitlines():
        if "command op=abort" in line:
            stamp = time.mktime(time.strptime(line[:19], "%Y-%m-%d %H:%M:%S"))
            out.append(stamp + int(line[20:23]) / 1e3)
    return out


def decels(folder: Path) -> list[float]:
    out = []
    for path in sorted((folder / "runs" / "sim").glob("*.json")):
        final = json.loads(path.read_text())
        out += [e["t"] for e in final.get("ur_events", []) if e["kind"] == "decel_start"]
    return sorted(out)


async def main(
    quick: bool = False,
    runs: int | None = None,
    only: str | None = None,
    rt_priority: int | None = None,
) -> dict[str, Any]:
    runs = runs or (1 if quick else 3)
    with tempfile.TemporaryDirectory(prefix="bench-service-") as tmp:
        b = Bench(Path(tmp), SCHEDULE[:2] if quick else SCHEDULE, rt_priority)
        t_start, load_start = time.monotonic(), os.getloadavg()
        procs: list[asyncio.subprocess.Process] = []
        try:
            await b.start()
            idle = await b.idle_cpu(3.0 if quick or only else IDLE_S)
            for _ in range(runs):
                await b.one_run("abort")
            attached = 0
            if only != "abort":
                await b.one_run("cli", cli=True)
                procs = await watchers(b.sock, WATCHERS)
                attached = await b.watchers_attached(WATCHERS)
                for _ in range(max(1, runs - 1)):
                    await b.one_run("watchers")
        finally:  # whatever failed: no watcher, service or simulated cell left behind
            for proc in procs:
                if proc.returncode is None:
                    proc.terminate()
            await asyncio.gather(*(proc.wait() for proc in procs))
            await b.stop()
        ds, reads = decels(Path(tmp)), abort_reads(Path(tmp))
        for a in b.aborts:
            after = [d for d in ds if a["t"] <= d <= a["t"] + MATCH_S]
            a["to_decel_ms"] = round((after[0] - a["t"]) * 1e3, 3) if after else None
            # The log's stamps have whole ms: a read in the write's millisecond shows as 0.
            read = [r for r in reads if a["wall"] - 0.001 <= r <= a["wall"] + MATCH_S]
            a["to_service_read_ms"] = round((read[0] - a["wall"]) * 1e3, 1) if read else None
            a["reply_ms"] = round(a["reply_ms"], 3)
            del a["t"], a["wall"]
        wall = time.monotonic() - t_start
    status = stats_ms(b.status_ms)
    return {
        "machine": machine(),
        "loadavg_at_start": [round(x, 2) for x in load_start],
        "scenario": SCENARIO,
        "rt_priority": rt_priority,
        "goals": GOALS,
        **abort_sections(b.aborts, attached),
        "status": {
            "what": "`status` round trip (request written → reply read) while a run streams",
            **status,
            "pass": status["p99"] is not None and status["p99"] <= GOALS["status_ms"],
        },
        "idle": {**idle, "pass": idle["cpu_pct_of_a_core"] <= GOALS["idle_pct"]},
        "runs_faulted": b.faults,
        "aborts": b.aborts,
        "wall_s": round(wall, 1),
    }


def abort_sections(aborts: list[dict[str, Any]], attached: int) -> dict[str, Any]:
    """The abort figures from the aborts' rows (``--summarize`` recomputes them from a saved
    result)."""
    taken = [a for a in aborts if a["taken"] and a["to_decel_ms"] is not None]
    by: dict[str, list[float]] = {"abort": [], "cli": [], "watchers": []}
    for a in taken:
        by[a["section"]].append(a["to_decel_ms"])
    socket = [a for a in taken if a["section"] != "cli" and a["to_service_read_ms"] is not None]
    reads = [a["to_service_read_ms"] for a in socket]
    onward = [a["to_decel_ms"] - a["to_service_read_ms"] for a in socket]
    raw, watched = stats_ms(by["abort"]), stats_ms(by["watchers"])
    delta = {
        k: None if raw[k] is None or watched[k] is None else round(watched[k] - raw[k], 3)
        for k in ("median", "p99")
    }
    return {
        "abort": {
            "what": "client's write of the abort on the control socket → decel_start at the "
            "fake UR controller (no watcher)",
            **raw,
            "pass": raw["p99"] is not None and raw["p99"] <= GOALS["abort_p99_ms"],
            "split_ms": {
                "what": "every abort over the socket (with and without watchers), in two: the "
                "write → the service's log line of the request (its loop has read it and "
                "writes the stop in the same step; whole ms), and from there → decel_start "
                "(the stop through RTDE into the fake controller's next cycles, in the "
                "simulated cell's process)",
                "to_service_read": stats_ms(reads),
                "service_read_to_decel": stats_ms(onward),
            },
        },
        "cli": {
            "what": "`sdi abort` launched → decel_start (Python start-up included)",
            **stats_ms(by["cli"]),
        },
        "watchers": {
            "what": f"as abort, {WATCHERS} `sdi status --watch --json` attached",
            "attached": attached,
            **watched,
            "delta_ms": delta,
            "pass": delta["median"] is not None
            and abs(delta["median"]) < GOALS["watchers_delta_ms"],
        },
    }


def table(r: dict[str, Any]) -> str:
    a, c, w, s, i = r["abort"], r["cli"], r["watchers"], r["status"], r["idle"]
    return "\n".join(
        [
            "| figure | measured | goal |",
            "|---|---|---|",
            f"| abort from another process → decelerating (n={a['n']}) | p99 {a['p99']} ms, "
            f"median {a['median']} ms | p99 ≤ 10 ms |",
            f"| `sdi abort` launched → decelerating (n={c['n']}) | median {c['median']} ms, "
            f"max {c['max']} ms | — |",
            f"| `sdi status` round trip while a run streams (n={s['n']}) | p99 {s['p99']} ms, "
            f"median {s['median']} ms | ≤ 5 ms |",
            "| 10 watchers attached: abort latency change | "
            + (
                "not run"
                if w["delta_ms"]["median"] is None
                else f"median {w['delta_ms']['median']:+} ms, p99 {w['delta_ms']['p99']:+} ms"
            )
            + " | < 1 ms |",
            f"| service idle, every device connected, no run | "
            f"{i['cpu_pct_of_a_core']} % of a core | ≤ 3 % |",
        ]
    )


def side_by_side(normal: dict[str, Any], rt: dict[str, Any], priority: int) -> str:
    """The figures at normal priority and at SCHED_FIFO ``priority``, one row each."""

    def row(what: str, goal: str, key: Any) -> str:
        return f"| {what} | {goal} | {key(normal)} | {key(rt)} |"

    def ms(sec: dict[str, Any]) -> str:
        med, p99 = (abs(v) if v == 0 else v for v in (sec["median"], sec["p99"]))  # no "-0.0"
        return f"median {med} ms, p99 {p99} ms (n = {sec['n']})"

    return "\n".join(
        [
            f"| figure | goal | normal priority | SCHED_FIFO {priority} |",
            "|---|---|---|---|",
            row(
                "abort from another process → decelerating",
                "p99 ≤ 10 ms",
                lambda r: ms(r["abort"]),
            ),
            row(
                "… write → the service has read it",
                "",
                lambda r: ms(r["abort"]["split_ms"]["to_service_read"]),
            ),
            row(
                "… read → decelerating",
                "",
                lambda r: ms(r["abort"]["split_ms"]["service_read_to_decel"]),
            ),
            row("`sdi abort` launched → decelerating", "—", lambda r: ms(r["cli"])),
            row("`sdi status` round trip while a run streams", "≤ 5 ms", lambda r: ms(r["status"])),
            row(
                f"{WATCHERS} `sdi status --watch` attached: change of the abort latency",
                "< 1 ms",
                lambda r: (
                    "not run"
                    if r["watchers"]["delta_ms"]["median"] is None
                    else f"median {r['watchers']['delta_ms']['median']:+} ms, "
                    f"p99 {r['watchers']['delta_ms']['p99']:+} ms"
                ),
            ),
            row(
                "the service idle, every device connected",
                "≤ 3 % of a core",
                lambda r: f"{r['idle']['cpu_pct_of_a_core']} %",
            ),
            row("runs that faulted on their own", "none", lambda r: len(r["runs_faulted"])),
        ]
    )


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="one short run per section, no file")
    ap.add_argument("--summarize", action="store_true", help="the saved result's figures again")
    ap.add_argument("-n", "--runs", type=int, default=None, help="runs of the abort section (3)")
    ap.add_argument(
        "--only", choices=["abort"], default=None, help="only the abort section (and status)"
    )
    ap.add_argument("--out", type=Path, default=RESULTS, help="where the JSON goes")
    ap.add_argument(
        "--rt-priority",
        type=int,
        metavar="N",
        help="also the same with `sdi service --rt-priority N` (the service's loop and the "
        "simulated cell's at SCHED_FIFO N), after the normal run: both side by side",
    )
    return ap.parse_args()


if __name__ == "__main__":
    args = parse_args()
    if args.summarize:  # the figures again from the saved rows
        results = json.loads(args.out.read_text())
        results.update(abort_sections(results["aborts"], results["watchers"]["attached"]))
    elif args.rt_priority is not None:  # both, one after the other, side by side
        normal = asyncio.run(main(args.quick, args.runs, args.only))
        rt = asyncio.run(main(args.quick, args.runs, args.only, args.rt_priority))
        normal["table_md"], rt["table_md"] = table(normal), table(rt)
        results = {"benchmark": "service", "normal": normal, "realtime": rt}
        results["table_md"] = side_by_side(normal, rt, args.rt_priority)
        if not args.quick:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(results, indent=2) + "\n")
        print(results["table_md"])
        raise SystemExit(0)
    else:
        results = asyncio.run(main(args.quick, args.runs, args.only))
    results["table_md"] = table(results)
    if not args.quick:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(results["table_md"])
    print(
        json.dumps({k: v for k, v in results.items() if k not in ("aborts", "table_md")}, indent=2)
    )
