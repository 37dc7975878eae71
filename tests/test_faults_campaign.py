"""The fault campaign's CI subset, its table, and the full disk.

Two insertions on the simulated cell (``insert_once``, as ``sdi run --faults``), one fault per
device class keyed to a state by the faults file's ``on_state``: the RTDE link dropped in
locate_part, the 2F unplugged in grasp, the FT 300 unplugged in locate_hole — each cleared
through the cell's control channel and the run retried, no fault firing twice — and the webcam
stalled in locate_part. Each must fault the run in its state, named. Asserted: the named
fault, the state, the order of events (applied → the run faulted → the arm told to stop), the
record readable — never timings (those are ``bench/faults.py``'s).
"""

from __future__ import annotations

import asyncio
import errno
import io
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.faults import (  # noqa: E402
    SIM_ARGS,
    Control,
    load_table,
    markdown,
    moving_at,
    until_ended,
    until_healthy,
)
from sdi_hw.cli.insertion import insert_once  # noqa: E402
from sdi_hw.config import load_scenario  # noqa: E402
from sdi_hw.executive.machine import Executive  # noqa: E402
from sdi_hw.fakes.cell import SimCell  # noqa: E402
from sdi_hw.fakes.cell_process import SimChild  # noqa: E402
from sdi_hw.record import RecordWriteFailed, RunRecorder  # noqa: E402
from sdi_hw.record.reader import read_record  # noqa: E402
from sdi_hw.run_states import PHASES  # noqa: E402

#: Generous: a run to each state on a loaded 2-core host.
WAIT_S = 150.0
#: Faults of the host's (not injected) a run may retry past.
MAX_HOST_FAULTS = 4
ENDS = ("done", "fault", "aborted")


@dataclass(frozen=True)
class Step:
    state: str
    device: str
    hook: str
    kind: tuple[str, ...]
    cause: str
    clear: str | None


#: One run: each fault cleared and retried, no fault firing twice; the last retry is aborted by
#: the operator past the last fault's state.
RETRIED = (
    Step("locate_part", "ur", "drop", ("LinkLost",), "RTDE", None),
    Step("grasp", "gripper", "unplug", ("RobotiqNoResponse",), "2F", "replug"),
    Step("locate_hole", "ft300", "unplug", ("FTStreamLost",), "FT 300 stream lost", "replug"),
)
#: Another, ending at its fault: a retry after a camera stall is not tried here (the camera's
#: monitor reads the frame from before the stall as the newest on the next look: see
#: docs/faults.md, "Findings").
ENDED = (Step("locate_part", "webcam", "stall", ("CameraStalled",), "camera stalled", None),)


async def _until(ex: Executive, states: tuple[str, ...]) -> str:
    async with asyncio.timeout(WAIT_S):
        while ex.state not in states:  # noqa: ASYNC110 - the executive has no state events
            await asyncio.sleep(0.005)
    return str(ex.state)


@pytest.mark.slow
@pytest.mark.timeout(600)
@pytest.mark.parametrize(
    ("steps", "retry"), [(RETRIED, True), (ENDED, False)], ids=["retried", "ended"]
)
async def test_one_fault_per_device_class_faults_its_state_named(
    tmp_path: Path, steps: tuple[Step, ...], retry: bool
) -> None:
    faults = tmp_path / "faults.toml"
    faults.write_text(
        "".join(
            f'[[fault]]\non_state = "{s.state}"\ndevice = "{s.device}"\nhook = "{s.hook}"\n'
            for s in steps
        )
    )
    sims: list[SimChild] = []
    seen: list[dict[str, Any]] = []
    host: list[str] = []

    async def beside(ex: Executive) -> None:
        ctl = await Control.open(sims[0].endpoints["control"])
        try:
            assert await until_ended(ex) == "fault"
            i = 0
            while True:
                assert ex.state == "fault" and ex.fault is not None
                raw = (await ctl.ask({"cmd": "fired"}))["fired"]
                fired = _injected(raw, steps)
                if len(fired) == i:
                    # Faulted before the step's fault fired: the host's (a 2-core machine
                    # shared with other suites stalls the cell's streams): retried past, up to 4.
                    host.append(f"{ex.fault.describe()} (cell's log: {raw})")
                    assert len(host) <= MAX_HOST_FAULTS, host
                    await until_healthy(ex)
                    await ex.request_retry()
                    continue
                step = steps[i]
                seen.append({"state": ex.fault.state, "kind": ex.fault.kind, "err": ex.fault.error})
                assert [(f["device"], f["hook"]) for f in fired] == [
                    (s.device, s.hook) for s in steps[: i + 1]
                ], "each fault fires once, on its state's first entry"
                if not retry:
                    return
                if step.clear:
                    await ctl.ask({"cmd": "fire", "device": step.device, "hook": step.clear})
                await until_healthy(ex)
                if i == len(steps) - 1:
                    # The last retry: past the last fault's state, then the operator aborts.
                    stopper = asyncio.create_task(_abort_in(ex, "approach"))
                    summary = await ex.request_retry()
                    await stopper
                    assert summary.state == "aborted" and summary.stopped_in == "approach"
                    return
                await ex.request_retry()
                i += 1
        finally:
            await ctl.close()

    out = await insert_once(
        load_scenario("expedited"),
        out_dir=tmp_path / "runs",
        faults=str(faults),
        on_executive=beside,
        on_sim=sims.append,
        sim_args=SIM_ARGS,
        report=False,
    )
    for step, got in zip(steps, seen, strict=True):
        assert got["state"] == step.state, (step, got)
        assert got["kind"] in step.kind, (step, got)
        assert step.cause in got["err"], (step, got)
    # The cell's log and the run's record agree on the order: each fault applied in its state,
    # then the run faulted there, then the arm told to stop, then the retry.
    assert out.sim is not None
    injected = _injected(out.sim["faults_fired"], steps)
    applied = [(f["device"], f["hook"], f["state"]) for f in injected]
    assert applied == [(s.device, s.hook, s.state) for s in steps]
    rec = read_record(out.record)
    assert rec.complete
    states = rec.topic("/executive/state")
    faulted = [e for e in states if e["to"] == "fault"]
    assert len(faulted) == len(steps) + len(host)
    for f in injected:
        # The first fault after the hook was applied is in the state it was applied in.
        first = next(e for e in faulted if e["t_s"] >= f["t"])
        assert first["from"] == f["state"], (f, first)
    retries = [e for e in states if e["to"] == "retry"]
    assert len(retries) == (len(faulted) if retry else 0)
    assert all(a["t_s"] < b["t_s"] for a, b in zip(faulted, retries, strict=False))
    events = out.sim["ur_events"]
    for e in faulted:
        if moving_at(events, e["t_s"]):  # the arm in a motion when the run faulted: stopped
            assert any(d["kind"] == "decel_start" and d["t"] >= e["t_s"] - 0.05 for d in events), (
                f"the arm was not stopped after the fault in {e['from']}"
            )
    assert sims[0].proc is not None and sims[0].proc.returncode is not None


def _injected(fired: list[dict[str, Any]], steps: tuple[Step, ...]) -> list[dict[str, Any]]:
    """The hooks the faults file fired (not the test's clearing ones)."""
    clears = {(s.device, s.clear) for s in steps}
    return [f for f in fired if (f["device"], f["hook"]) not in clears]


async def _abort_in(ex: Executive, state: str) -> None:
    await _until(ex, (*PHASES, "retry"))  # the retry has begun: the run left its end
    await _until(ex, (state, *ENDS))
    await ex.request_abort("operator")


def test_the_table_covers_every_hook_of_the_fakes_and_is_in_the_docs() -> None:
    rows, not_faults = load_table()
    cell = SimCell("card")
    for device in ("ur", "gripper", "ft300", "webcam", "world"):
        covered = {r.hook for r in rows if r.device == device} | set(not_faults[device])
        assert covered == set(cell.hooks(device)), device
    assert {"host", "operator", "disk"} <= {r.device for r in rows}
    for r in rows:
        assert r.outcome in ("fault", "tolerated", "aborted", "test"), r.id
        assert (r.outcome == "fault") == bool(r.error), r.id
        assert r.outcome != "tolerated" or r.tolerated, r.id
    assert markdown(rows) in (ROOT / "docs" / "faults.md").read_text()


class _FillingFile(io.FileIO):
    """A file on a disk that fills after ``room`` bytes: then every write is ENOSPC."""

    room = 40_000

    def write(self, b: Any) -> int:
        if self.tell() + len(b) > self.room:
            raise OSError(errno.ENOSPC, "No space left on device")
        return super().write(b)


def test_a_full_disk_keeps_the_record_up_to_then_readable(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "run.mcap"
    real_open = Path.open

    def filling_open(self: Path, mode: str = "r", *a: Any, **kw: Any) -> Any:
        if self == path and "w" in mode:
            return _FillingFile(str(self), "w")
        return real_open(self, mode, *a, **kw)

    monkeypatch.setattr(Path, "open", filling_open)
    rec = RunRecorder(path, metadata={"scenario": "card"})
    for i in range(20_000):
        rec.write("/executive/state", {"from": "a", "to": "b", "trigger": "next", "t_s": i})
    with pytest.raises(RecordWriteFailed, match=r"run record .* cannot be written: .*No space"):
        rec.close()
    assert isinstance(rec.failure, RecordWriteFailed)
    monkeypatch.undo()
    got = read_record(path)
    assert not got.complete and 0 < got.count < 20_000
    ts = [p["t_s"] for p in got.topic("/executive/state")]
    assert ts == list(range(len(ts))), "what was written before the disk filled reads back"
