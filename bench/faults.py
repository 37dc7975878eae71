"""The fault campaign: every fault of ``bench/faults_table.toml`` in every state of its row, one
insertion each on the simulated cell, classified against the table (``docs/faults.md``).

Each case is one ``insert_once`` (what ``sdi run --faults`` runs) with a faults file keying the
fake's hook to the state (``on_state``, relayed by the run over the cell's control channel),
or, for the bench's own injections, a hook beside the executive (``host``: a helper process
SIGSTOPs this process, the executive's, for the row's seconds; ``operator``: the abort). Per
case: the outcome against the row (fault named — class, device, cause — in that state; or
aborted; or tolerated: the run succeeded), the detection latency (the cell's log of the hook
applied → the record's entry into ``fault``), the arm stopped (the fake controller's first
``decel_start`` after the fault, or the arm not moving), the gripper still holding the part if
it held it, the record complete and readable, no process left; then the row's clearing hooks
and a retry, and whether the run then succeeds.

    .venv/bin/python bench/faults.py                      # the whole table (hours: see --plan)
    .venv/bin/python bench/faults.py --rows ft300.unplug,ur.drop --states locate_hole,tilt
    .venv/bin/python bench/faults.py --plan               # the cases and an expected duration
    .venv/bin/python bench/faults.py --markdown           # the table for docs/faults.md

Writes ``bench/results/faults.json`` (``--out``) and ``bench/results/faults.png`` (the matrix).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench._machine import machine  # noqa: E402
from sdi_hw.cli.insertion import RunOutcome, insert_once  # noqa: E402
from sdi_hw.config import load_scenario  # noqa: E402
from sdi_hw.executive.machine import Executive  # noqa: E402
from sdi_hw.executive.ports import RunView  # noqa: E402
from sdi_hw.fakes.cell_process import SimChild  # noqa: E402
from sdi_hw.record.reader import read_record  # noqa: E402
from sdi_hw.run_states import PHASES  # noqa: E402

TABLE = ROOT / "bench" / "faults_table.toml"
RESULTS = ROOT / "bench" / "results"
#: The injections a faults file schedules (the fakes' hooks); the others are the bench's.
SIM_DEVICES = ("ur", "gripper", "ft300", "webcam", "world")
#: The simulated cell's options: a replugged serial fake keeps its path (its retry reconnects).
SIM_ARGS = ["--stable-serial-paths"]
#: The error class → the device a fault names.
DEVICE_OF = {
    "LinkLost": "ur",
    "ProtocolError": "ur",
    "ProtectiveStop": "ur",
    "EmergencyStop": "ur",
    "ArmSafetyStop": "ur",
    "WatchdogTripped": "ur",
    "ProgramStopped": "ur",
    "RobotiqNoResponse": "gripper",
    "RobotiqLinkError": "gripper",
    "GripperFault": "gripper",
    "GripperCommandError": "gripper",
    "PartLost": "gripper",
    "FTStreamLost": "ft300",
    "FTLinkLost": "ft300",
    "FTStaleData": "ft300",
    "CameraStalled": "webcam",
    "NotSeen": "webcam",
}
#: The arm must be decelerating this soon after the fault is raised (the issue's figure).
ARM_STOP_BOUND_MS = 50.0
#: Waits of the bench (generous: a loaded 2-core host).
WAIT_S = 120.0
#: How long a cleared fault may take to read well again before the retry is given up (s).
HEAL_S = 30.0
#: Rough wall time of one case (s): the cell's start, the run to the state, a retry to the end.
CASE_S = {"fault_only": 45.0, "with_retry": 100.0}
ENDS = ("done", "fault", "aborted")
#: The states whose entry finds the part in the fingers (the table's group).
HELD = tuple(tomllib.loads(TABLE.read_text())["groups"]["held"])


@dataclass(frozen=True)
class Row:
    """One row of the table (``bench/faults_table.toml``'s comment says what each key means)."""

    id: str
    device: str
    hook: str
    what: str
    states: tuple[str, ...]
    outcome: str
    args: dict[str, Any] = field(default_factory=dict)
    error: tuple[str, ...] = ()
    cause: str = ""
    bound_ms: float | None = None
    real_bound_ms: float | None = None
    clear: tuple[dict[str, Any], ...] = ()
    retry: bool = False
    tolerated: str = ""
    test: str = ""


def load_table(path: Path = TABLE) -> tuple[list[Row], dict[str, list[str]]]:
    """The rows and the ``[not_faults]`` lists of the table."""
    data = tomllib.loads(path.read_text())
    groups: dict[str, list[str]] = data["groups"]
    rows = []
    for r in data["row"]:
        states = r.get("states", [])
        states = groups[states] if isinstance(states, str) else states
        bad = [s for s in states if s not in PHASES]
        if bad:
            raise ValueError(f"row {r['id']}: states {bad} are not phases")
        rows.append(
            Row(
                id=r["id"],
                device=r["device"],
                hook=r["hook"],
                what=r["what"],
                states=tuple(states),
                outcome=r["outcome"],
                args=dict(r.get("args", {})),
                error=tuple(r.get("error", ())),
                cause=r.get("cause", ""),
                bound_ms=r.get("bound_ms"),
                real_bound_ms=r.get("real_bound_ms"),
                clear=tuple(r.get("clear", ())),
                retry=bool(r.get("retry", False)),
                tolerated=r.get("tolerated", ""),
                test=r.get("test", ""),
            )
        )
    return rows, data["not_faults"]


def markdown(rows: list[Row]) -> str:
    """The table as Markdown (docs/faults.md)."""
    out = [
        "| fault | hook (args) | states | expected | bound (sim / real) | cleared by, retry |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        args = ", ".join(f"{k}={v}" for k, v in r.args.items())
        states = "all phases" if r.states == PHASES else ", ".join(r.states) or "—"
        if r.outcome == "fault":
            exp = f"fault: {' / '.join(f'`{e}`' for e in r.error)}"
            exp += f' "{r.cause}"' if r.cause else ""
        elif r.outcome == "tolerated":
            exp = f"tolerated: {r.tolerated}"
        elif r.outcome == "test":
            exp = f"in a test: `{r.test}`"
        else:
            exp = r.outcome
        bound = "—" if r.bound_ms is None else f"{r.bound_ms:g} ms"
        if r.real_bound_ms is not None:
            bound += f" / {r.real_bound_ms:g} ms"
        clear = ", ".join(f"{c['device']}.{c['hook']}" for c in r.clear) or "itself"
        retry = "retry" if r.retry else "no retry"
        if r.outcome == "tolerated":
            clear = "—"
        out.append(
            f"| {r.what} | `{r.device}.{r.hook}`({args}) | {states} | {exp} | {bound} | "
            f"{clear}; {retry if r.outcome != 'tolerated' else '—'} |"
        )
    return "\n".join(out) + "\n"


# --- one case ------------------------------------------------------------------------------


class Control:
    """The bench's client of the simulated cell's control channel."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.reader, self.writer = reader, writer

    @classmethod
    async def open(cls, endpoint: dict[str, Any]) -> Control:
        return cls(*await asyncio.open_connection(endpoint["host"], endpoint["port"]))

    async def ask(self, req: dict[str, Any]) -> dict[str, Any]:
        self.writer.write(json.dumps(req).encode() + b"\n")
        reply: dict[str, Any] = json.loads(await self.reader.readline())
        if not reply.get("ok"):
            raise RuntimeError(f"control channel: {reply.get('error')}")
        return reply

    async def close(self) -> None:
        self.writer.close()
        with contextlib.suppress(ConnectionError):
            await self.writer.wait_closed()


async def _until_state(ex: Executive, states: tuple[str, ...], timeout_s: float = WAIT_S) -> str:
    async with asyncio.timeout(timeout_s):
        # The executive offers a hook no subscription to its states: look every 5 ms.
        while ex.state not in states:  # noqa: ASYNC110
            await asyncio.sleep(0.005)
    return str(ex.state)


async def until_ended(ex: Executive, timeout_s: float = WAIT_S) -> str:
    """Until the run has ended (done, aborted, or fault with its fault filled in: the state is
    entered before its callback names the fault)."""
    async with asyncio.timeout(timeout_s):
        while ex.state not in ENDS or (ex.state == "fault" and ex.fault is None):  # noqa: ASYNC110
            await asyncio.sleep(0.005)
    return str(ex.state)


async def until_healthy(ex: Executive, timeout_s: float = WAIT_S) -> None:
    """Until every device monitor of the run's health watcher reads well (a link back, a port
    replugged): what an operator waits for before a retry."""
    try:
        async with asyncio.timeout(timeout_s):
            # The monitors are synchronous checks, no events: look every 10 ms.
            while unhealthy(ex):  # noqa: ASYNC110
                await asyncio.sleep(0.01)
    except TimeoutError:
        raise TimeoutError(f"still unhealthy after {timeout_s} s: {unhealthy(ex)}") from None


def unhealthy(ex: Executive) -> list[str]:
    """What the run's device monitors report now (empty: every device well)."""
    if ex.health is None:
        return []
    view, now = RunView(state="retry"), time.monotonic()
    errs = [m.check(now, view) for m in ex.health.monitors]
    return [f"{m.device}: {e}" for m, e in zip(ex.health.monitors, errs, strict=True) if e]


def _sigstop_self(seconds: float) -> subprocess.Popen[bytes]:
    """A helper process that stops this one (the executive's) for ``seconds``, then resumes it."""
    pid = os.getpid()
    script = f"kill -STOP {pid}; sleep {seconds}; kill -CONT {pid}"
    return subprocess.Popen(["sh", "-c", script])


def _children() -> list[int]:
    """This process's live child processes (from /proc)."""
    me, out = os.getpid(), []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[1]) == me and fields[0] != "Z":
            out.append(int(d.name))
    return out


async def run_case(
    row: Row,
    state: str,
    out_dir: Path,
    *,
    scenario: str = "expedited",
    retry: bool = True,
) -> dict[str, Any]:
    """One injection of ``row`` on the entry of ``state``: the run, the checks, the retry."""
    sc = load_scenario(scenario)
    work = Path(tempfile.mkdtemp(prefix="sdi-faults-"))
    faults = None
    if row.device in SIM_DEVICES:
        faults = work / "faults.toml"
        args = ", ".join(f"{k} = {json.dumps(v)}" for k, v in row.args.items())
        faults.write_text(
            f'[[fault]]\non_state = "{state}"\ndevice = "{row.device}"\nhook = "{row.hook}"\n'
            f"args = {{ {args} }}\n"
        )
    case: dict[str, Any] = {"row": row.id, "state": state, "events": []}
    sims: list[SimChild] = []

    def note(what: str, **kw: Any) -> None:
        case["events"].append({"t": time.monotonic(), "event": what, **kw})

    async def beside(ex: Executive) -> None:
        ctl = await Control.open(sims[0].endpoints["control"])
        try:
            await _inject_and_retry(ex, ctl)
        finally:
            await ctl.close()

    async def _inject_and_retry(ex: Executive, ctl: Control) -> None:
        if await _until_state(ex, (state, *ENDS)) != state:
            # Ended before this loop saw the state: entered (and faulted there) or not?
            await until_ended(ex)
            entries = (await ctl.ask({"cmd": "state"}))["entries"]
            if row.device not in SIM_DEVICES or state not in [e[0] for e in entries]:
                case["not_reached"] = asdict(ex.summary())
                return
        note("entered", state=state)
        if row.device == "host":
            helper = _sigstop_self(float(row.args["seconds"]))
            await asyncio.to_thread(helper.wait)
            note("host_stalled", seconds=row.args["seconds"])
        elif row.device == "operator":
            note("abort_requested")
            await ex.request_abort("operator")
        end = await until_ended(ex, WAIT_S * 3)
        note("ended", state=end)
        case["first"] = asdict(ex.summary())
        case["world_at_end"] = (await ctl.ask({"cmd": "world"}))["world"]
        if end == "done" or not retry or not row.retry:
            return
        for c in row.clear:
            r = await ctl.ask({"cmd": "fire", "device": c["device"], "hook": c["hook"]})
            note("cleared", hook=f"{c['device']}.{c['hook']}", t_fired=r["fired"]["t"])
        try:  # a link's reconnect, a replugged port opened again
            await until_healthy(ex, HEAL_S)
        except TimeoutError:
            case["retry"] = {"state": ex.state, "success": False, "unhealthy": unhealthy(ex)}
            return
        note("retry")
        try:
            summary = await ex.request_retry()
            case["retry"] = {
                "state": summary.state,
                "success": summary.success,
                "fault": summary.fault,
            }
        except Exception as exc:  # a refused retry is an outcome to report
            case["retry"] = {"state": ex.state, "success": False, "refused": str(exc)}
        note("retry_ended", state=ex.state)

    t0 = time.monotonic()
    try:
        outcome: RunOutcome = await insert_once(
            sc,
            out_dir=out_dir,
            faults=None if faults is None else str(faults),
            on_executive=beside,
            on_sim=sims.append,
            sim_args=SIM_ARGS,
            report=False,
        )
    except Exception as exc:
        case["error"] = f"{type(exc).__name__}: {exc}"
        case["verdict"] = "bench error"
        return case
    case["wall_s"] = time.monotonic() - t0
    case["sim_pid"] = sims[0].pid if sims else None
    if "not_reached" in case:  # the run ended before the state: no injection happened
        f = case["not_reached"].get("fault") or {}
        case["verdict"] = f"not reached: ended {case['not_reached']['state']} ({f.get('kind')})"
        return case
    classify(row, state, case, outcome)
    return case


def classify(row: Row, state: str, case: dict[str, Any], outcome: RunOutcome) -> None:
    """Fill ``case`` with the checks against ``row`` (``verdict``: pass / FAIL: why)."""
    sim = outcome.sim or {}
    rec = read_record(outcome.record)
    case["record"] = {"path": str(outcome.record), "complete": rec.complete, "count": rec.count}
    entries = rec.topic("/executive/state")
    first_end = next((e for e in entries if e["to"] in ("fault", "aborted", "done")), None)
    fired = [f for f in sim.get("faults_fired", []) if f["hook"] == row.hook]
    applied = next((f["t"] for f in fired), None)
    if row.device in ("host", "operator"):
        applied = next(
            (e["t"] for e in case["events"] if e["event"] in ("host_stalled", "abort_requested")),
            None,
        )
    first = case.get("first", {})
    fault = first.get("fault") or {}
    case["fired"] = fired
    case["ended"] = None if first_end is None else first_end["to"]
    case["fault"] = {
        "kind": fault.get("kind"),
        "device": DEVICE_OF.get(fault.get("kind", ""), None),
        "state": fault.get("state") or first.get("stopped_in"),
        "error": fault.get("error"),
    }
    latency = None
    if applied is not None and first_end is not None and first_end["to"] != "done":
        latency = (first_end["t_s"] - applied) * 1000
    case["detection_ms"] = latency
    # The arm: the fake controller's first deceleration after the fault was raised.
    decel = None
    if first_end is not None and first_end["to"] != "done":
        t_end = first_end["t_s"]
        if moving_at(sim.get("ur_events", []), t_end):
            decels = [e["t"] for e in sim.get("ur_events", []) if e["kind"] == "decel_start"]
            after = [t for t in decels if t >= t_end - 0.05]
            decel = float("inf") if not after else (after[0] - t_end) * 1000
    case["arm_decel_ms"] = decel  # None: the arm was not moving when the run faulted
    world = case.get("world_at_end", {})
    held_before = state in HELD
    case["gripper_holding"] = bool(world.get("part_grasped")) if held_before else None
    left = [p for p in _children() if p != case.get("sim_pid")]
    sim_alive = False
    if case.get("sim_pid"):
        try:
            os.kill(int(case["sim_pid"]), 0)
            sim_alive = True
        except ProcessLookupError:
            sim_alive = False
    case["processes_left"] = len(left) + int(sim_alive)
    why = []
    if row.outcome == "tolerated":
        if not first.get("success"):
            why.append(f"not tolerated: {fault.get('kind')} in {fault.get('state')}")
    elif row.outcome in ("fault", "aborted"):
        if case["ended"] != ("fault" if row.outcome == "fault" else "aborted"):
            why.append(f"ended {case['ended']}, expected {row.outcome}")
        elif row.outcome == "fault":
            if fault.get("kind") not in row.error:
                why.append(f"named {fault.get('kind')}, expected one of {list(row.error)}")
            if row.cause and row.cause not in (fault.get("error") or ""):
                why.append(f"cause {fault.get('error')!r} lacks {row.cause!r}")
            if case["fault"]["state"] != state:
                why.append(f"faulted in {case['fault']['state']}, injected in {state}")
        if row.bound_ms is not None and latency is not None and latency > row.bound_ms:
            why.append(f"detected in {latency:.0f} ms > {row.bound_ms:g} ms")
        if decel is not None and decel > ARM_STOP_BOUND_MS:
            why.append(f"arm decelerating {decel:.1f} ms after the fault")
        if held_before and row.hook not in ("slip_part",) and not case["gripper_holding"]:
            why.append("gripper no longer holds the part")
    if not rec.complete or rec.count == 0:
        why.append("record incomplete or empty")
    if case["processes_left"]:
        why.append(f"{case['processes_left']} processes left")
    case["host"] = sim.get("host", {})
    case["verdict"] = "pass" if not why else "FAIL: " + "; ".join(why)
    if why and _hosts_fault(row, case):
        case["verdict"] = "host: " + "; ".join(why)


def moving_at(events: list[dict[str, Any]], t: float) -> bool:
    """Whether the fake arm was in a motion at ``t`` (its last motion event before then was a
    start, not an end, a deceleration or a rest)."""
    before = [e for e in events if e["t"] <= t and e["kind"] != "protective_stop"]
    return bool(before) and before[-1]["kind"] == "motion_start"


def _hosts_fault(row: Row, case: dict[str, Any]) -> bool:
    """A failed case whose fault is another device's while the simulated cell fell behind real
    time (its controller stalled past the RTDE bound, or the FT 300's stream paused past its
    own): the host's load, not the injection — inconclusive, to be run again."""
    named = case["fault"]["device"]
    if named is None or named == row.device:
        return False
    h = case.get("host", {})
    return h.get("ur_longest_stall_s", 0.0) >= 0.25 or h.get("ft300_longest_gap_s", 0.0) >= 0.25


# --- the campaign --------------------------------------------------------------------------


def plan(rows: list[Row], states: set[str] | None = None) -> list[tuple[Row, str]]:
    """The cases (row, state): every state of every row (of ``states`` only, if given)."""
    return [
        (r, s)
        for r in rows
        if r.outcome != "test"
        for s in r.states
        if states is None or s in states
    ]


def expected_s(cases: list[tuple[Row, str]]) -> float:
    """The cases' expected wall time (s): a tolerated fault or a retry runs to the end."""
    return sum(
        CASE_S["with_retry" if r.retry or r.outcome == "tolerated" else "fault_only"]
        for r, _ in cases
    )


def draw_matrix(results: list[dict[str, Any]], rows: list[Row], path: Path) -> None:
    """The faults × states matrix: pass / fail / not in the row, per cell."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    ids = [r.id for r in rows if r.outcome != "test"]
    grid = np.full((len(ids), len(PHASES)), np.nan)
    for c in results:
        if c["row"] in ids:
            verdict = str(c.get("verdict", ""))
            ok = verdict == "pass"
            retry = c.get("retry", {}).get("success")
            value = 2 if ok and retry else int(ok)
            if verdict.startswith(("host", "not reached", "bench error")):
                value = 3
            grid[ids.index(c["row"]), PHASES.index(c["state"])] = value
    fig, ax = plt.subplots(figsize=(10, 0.35 * len(ids) + 1.5))
    cmap = matplotlib.colors.ListedColormap(["#d62728", "#8fd18f", "#2ca02c", "#bbbbbb"])
    ax.imshow(np.ma.masked_invalid(grid), cmap=cmap, vmin=0, vmax=3, aspect="auto")
    ax.set_xticks(range(len(PHASES)), PHASES, rotation=45, ha="right")
    ax.set_yticks(range(len(ids)), ids)
    for i in range(len(ids)):
        for j in range(len(PHASES)):
            if np.isnan(grid[i, j]):
                ax.text(j, i, "·", ha="center", va="center", color="#999")
    ax.set_title(
        "fault campaign: red fail, green pass, dark green pass + retry succeeded\n"
        "grey: inconclusive (the host's load, the state never reached, a bench error)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


async def campaign(args: argparse.Namespace) -> int:
    rows, _ = load_table()
    if args.rows:
        want = set(args.rows.split(","))
        rows = [r for r in rows if r.id in want]
    cases = plan(rows, set(args.states.split(",")) if args.states else None)
    print(f"{len(cases)} cases, about {expected_s(cases) / 60:.0f} min", file=sys.stderr)
    if args.plan:
        for r, s in cases:
            print(f"  {r.id} @ {s}", file=sys.stderr)
        return 0
    results = []
    with tempfile.TemporaryDirectory(prefix="sdi-faults-runs-") as runs:
        for r, s in cases:
            t = time.monotonic()
            res = await run_case(r, s, Path(runs), scenario=args.scenario, retry=not args.no_retry)
            res.pop("events", None) if not args.events else None
            results.append(res)
            # Written after every case: a campaign of hours stopped halfway keeps its cases.
            await asyncio.to_thread(
                write_results, {"machine": None, "cases": results}, rows, Path(args.out)
            )
            print(
                f"{r.id:24s} {s:12s} {res.get('verdict')}  detect {res.get('detection_ms')}"
                f"  retry {res.get('retry')}  ({time.monotonic() - t:.0f} s)",
                file=sys.stderr,
            )
    passed = sum(c.get("verdict") == "pass" for c in results)
    retried = [c for c in results if "retry" in c]
    summary = {
        "cases": len(results),
        "passed": passed,
        "host_inconclusive": sum(str(c.get("verdict", "")).startswith("host") for c in results),
        "not_reached": sum(str(c.get("verdict", "")).startswith("not reached") for c in results),
        "retried": len(retried),
        "retry_succeeded": sum(bool(c["retry"].get("success")) for c in retried),
        "processes_left": sum(c.get("processes_left", 0) for c in results),
    }
    out = {"machine": machine(), "summary": summary, "cases": results}
    await asyncio.to_thread(write_results, out, rows, Path(args.out))
    print(json.dumps(summary), file=sys.stderr)
    return 0 if passed == len(results) else 1


def write_results(out: dict[str, Any], rows: list[Row], path: Path) -> None:
    """The JSON and, beside it, the matrix PNG."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1, default=str) + "\n")
    draw_matrix(out["cases"], rows, path.with_suffix(".png"))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rows", help="comma-separated row ids (default: every row)")
    p.add_argument("--states", help="comma-separated states (default: each row's)")
    p.add_argument("--scenario", default="expedited")
    p.add_argument("--no-retry", action="store_true", help="do not clear and retry")
    p.add_argument("--events", action="store_true", help="keep each case's event list")
    p.add_argument("--plan", action="store_true", help="list the cases and the expected time")
    p.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    p.add_argument("--out", default=str(RESULTS / "faults.json"))
    args = p.parse_args()
    if args.markdown:
        print(markdown(load_table()[0]), end="")
        return 0
    return asyncio.run(campaign(args))


if __name__ == "__main__":
    sys.exit(main())
