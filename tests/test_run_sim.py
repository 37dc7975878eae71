"""The executive on the simulated cell (a child ``sdi sim``), the real drivers over the wire:
aborts in moving states reach the fake controller as a deceleration, retries resume (also
after an injected fault), and a guard that never trips ends in a clear error.

The controller's events come back from the child when it stops (``SimCell.final_report``),
stamped with the system's monotonic clock, the same clock this process reads.
"""

from __future__ import annotations

import asyncio
import dataclasses
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sdi_hw.cli.insertion import insert_once
from sdi_hw.config import load_scenario
from sdi_hw.executive.machine import Executive
from sdi_hw.executive.options import run_options
from sdi_hw.record.reader import read_record

#: Any single step of the run on a busy 2-core machine (a view move plus the frames, a grasp).
STEP_TIMEOUT_S = 60.0
#: An arm moving at least this fast (m/s) is mid-motion: an abort then must decelerate it.
MOVING_M_S = 0.002
#: Bound in this test between the abort and the controller's ``decel_start``. The figure
#: itself (goal 50 ms) is measured by ``bench/run_abort.py``; a test asserts the order and a
#: bound a loaded machine always meets.
DECEL_BOUND_S = 0.5

#: A whole test: the cell's start, the steps, the cell's stop.
TEST_TIMEOUT_S = 400

pytestmark = [pytest.mark.slow, pytest.mark.timeout(TEST_TIMEOUT_S)]


async def _until(ex: Executive, cond: Any, timeout_s: float = STEP_TIMEOUT_S) -> None:
    """Until ``cond()`` holds, checked as each 500 Hz RTDE state arrives (event-driven); on
    a timeout, what the run was doing (its state and when it entered it, the age of the
    newest RTDE state, how late this loop's own timer came), so that a stall is told from
    a run that went elsewhere."""
    rtde = ex.raw_devices.arm.arm.rtde
    loop = asyncio.get_running_loop()
    due = loop.time() + timeout_s
    try:
        await rtde.wait_for(lambda _s: bool(cond()), timeout_s)
    except TimeoutError:
        entered = ex._entered[-1] if ex._entered else None
        since = None if entered is None else round(time.monotonic() - entered[1], 2)
        raise AssertionError(
            f"condition not met within {timeout_s:.0f} s: run in {ex.state!r} (entered "
            f"{since} s ago), newest RTDE state {rtde.age_s():.3f} s old, this loop's timer "
            f"{loop.time() - due:.2f} s late"
        ) from None


def _moving(ex: Executive) -> bool:
    arm = ex.raw_devices.arm.arm  # the UrArm adapter's sdi_hw.drivers.ur.arm.Arm
    return float(np.linalg.norm(arm.tcp_speed()[:3])) > MOVING_M_S


#: A streamed phase counts as under way this long after its stream began: before that the
#: arm may still be settling from the previous phase's last move. Shorter than one regrasp
#: chunk (``CellOptions.regrasp_chunk_s``, 0.25 s): each chunk is a stream of its own.
STREAM_UNDER_WAY_S = 0.1


def _streaming(ex: Executive) -> bool:
    """The current state's own servo stream is under way (``Progress`` holds its segment
    only while it runs)."""
    p = ex.proc.progress
    return len(p.seg_t) >= 2 and time.monotonic() - p.seg_t0 > STREAM_UNDER_WAY_S


def _decel_latencies(out: Any, aborts: list[tuple[str, float]]) -> None:
    """Each abort reached the fake controller as a deceleration, within the bound."""
    assert out.sim is not None
    decels = [e["t"] for e in out.sim["ur_events"] if e["kind"] == "decel_start"]
    for state, t_abort in aborts:
        after = [t for t in decels if t >= t_abort]
        assert after, f"no deceleration at the controller after the abort in {state}"
        assert after[0] - t_abort < DECEL_BOUND_S, (state, after[0] - t_abort)


def _moving_in(ex: Executive, state: str) -> bool:
    """In ``state`` with the arm moving by that state's own command."""
    streamed = state in ("tilt", "regrasp", "tilt2", "tuck")
    return ex.state == state and (_streaming(ex) or not streamed) and _moving(ex)


async def _abort_when_moving_in(ex: Executive, state: str, aborts: list[tuple[str, float]]) -> None:
    await _until(ex, lambda: _moving_in(ex, state))
    aborts.append((state, time.monotonic()))
    await ex.request_abort(f"test abort in {state}")
    assert ex.state == "aborted"


def _faults_file(tmp_path: Path) -> Path:
    # The hole's tag is covered from the start and uncovered 6 s after the grasp, so the
    # first sighting of the hole fails however slowly the host gets there (locate_hole begins
    # 1-3 s after the grasp since session 15, when a look began to stay at its view: a retried
    # look takes ~1 s, and 12 s outlasted ten of them) and a retry, or a few, succeeds.
    p = tmp_path / "faults.toml"
    p.write_text(
        '[[fault]]\nat_s = 0.0\ndevice = "webcam"\nhook = "occlude"\n'
        "args = { tag_id = 2 }\n\n"
        '[[fault]]\non = "part_grasped"\ndelay_s = 6.0\ndevice = "webcam"\n'
        'hook = "occlude"\nargs = { tag_id = 2, on = false }\n'
    )
    return p


async def test_aborts_decelerate_the_arm_and_retries_resume(tmp_path: Path) -> None:
    aborts: list[tuple[str, float]] = []
    log: list[str] = []

    async def operator(ex: Executive) -> None:
        # 1. abort mid-motion in grasp; a retry resumes at locate_part.
        await _abort_when_moving_in(ex, "grasp", aborts)
        retry = asyncio.create_task(ex.request_retry())
        # 2. the hole's tag is covered: locate_hole faults; retry until it is uncovered.
        for _ in range(20):
            await _until(ex, lambda: ex.state == "fault" or ex.state == "contact_g")
            if ex.state != "fault":
                break
            s = await retry
            assert s.stopped_in == "locate_hole", s
            log.append(s.fault["kind"])
            retry = asyncio.create_task(ex.request_retry())
            await _until(ex, lambda: ex.state != "fault")  # the retry has begun
        # 3. abort while searching for G; a retry resumes at approach (it lifts first).
        await _abort_when_moving_in(ex, "contact_g", aborts)
        await retry
        retry = asyncio.create_task(ex.request_retry())
        await _until(ex, lambda: ex.state == "approach")
        log.append("resumed at approach")
        # 4. abort in the regrasp (arm stream and opening together); the run ends there.
        await _abort_when_moving_in(ex, "regrasp", aborts)
        await retry

    out = await insert_once(
        load_scenario("card"),
        out_dir=tmp_path / "runs",
        faults=str(_faults_file(tmp_path)),
        on_executive=operator,
        report=False,
    )
    s = out.summary
    assert s.state == "aborted" and s.stopped_in == "regrasp", s
    assert [a[0] for a in aborts] == ["grasp", "contact_g", "regrasp"]
    assert log and log[0] == "NotSeen" and log[-1] == "resumed at approach", log
    # The controller decelerated after each abort, promptly.
    _decel_latencies(out, aborts)
    # The record is readable afterwards and tells the story.
    rec = read_record(out.record)
    assert rec.complete
    moves = [(m["from"], m["to"]) for m in rec.topic("/executive/state")]
    assert ("grasp", "aborted") in moves and ("retry", "locate_part") in moves
    assert ("locate_hole", "fault") in moves and ("retry", "locate_hole") in moves
    assert ("contact_g", "aborted") in moves and ("retry", "approach") in moves
    assert moves[-1] == ("regrasp", "aborted")


async def test_a_guard_that_never_trips_faults_with_a_clear_error(tmp_path: Path) -> None:
    # The edge search starts 60 mm above the card's top edge with only 20 mm to search.
    opts = dataclasses.replace(run_options(), edge_clearance_mm=60.0, edge_search_extra_mm=-40.0)
    out = await insert_once(
        load_scenario("card"), out_dir=tmp_path / "runs", options=opts, report=False
    )
    s = out.summary
    assert s.state == "fault" and s.stopped_in == "grasp", s
    assert s.fault["kind"] == "GuardNotTripped"
    assert "guard 'edge_search' never tripped: threshold 3.00 N" in s.fault["error"]
    assert out.sim is not None and out.sim["world"]["part_grasped"] is False
    assert read_record(out.record).complete


async def test_abort_in_each_state_up_to_the_tilt_resumes_and_abort_in_tuck_holds_the_part(
    tmp_path: Path,
) -> None:
    aborts: list[tuple[str, float]] = []
    resumed: list[str] = []

    async def operator(ex: Executive) -> None:
        # Up to the first tilt the grasp made at δ0 still holds: each abort is retried, and
        # the retry resumes where it is safe (the view moves, the approach, which first lifts
        # the part out of the hole along its normal).
        retry: asyncio.Task[Any] | None = None
        for state in ("locate_part", "locate_hole", "approach", "tilt"):
            await _abort_when_moving_in(ex, state, aborts)
            if retry is not None:
                await retry
            retry = asyncio.create_task(ex.request_retry())
            await _until(ex, lambda: ex.state not in ("aborted", "retry"))
            resumed.append(ex.state)
        # The tuck, the last motion with the part in the fingers; the run ends there.
        await _abort_when_moving_in(ex, "tuck", aborts)
        assert retry is not None
        await retry

    out = await insert_once(
        load_scenario("card"), out_dir=tmp_path / "runs", on_executive=operator, report=False
    )
    s = out.summary
    assert s.state == "aborted" and s.stopped_in == "tuck", s
    assert [a[0] for a in aborts] == ["locate_part", "locate_hole", "approach", "tilt", "tuck"]
    assert resumed == ["locate_part", "locate_hole", "approach", "approach"]
    _decel_latencies(out, aborts)
    # The gripper held through the abort in the tuck: the part is still in the fingers.
    assert out.sim is not None and out.sim["world"]["part_grasped"] is True
    rec = read_record(out.record)
    assert rec.complete
    moves = [(m["from"], m["to"]) for m in rec.topic("/executive/state")]
    assert ("tilt", "aborted") in moves and ("retry", "approach") in moves
    assert moves[-1] == ("tuck", "aborted")


@pytest.mark.parametrize("state", ["tilt2", "release"])
async def test_abort_in_the_last_phases_stops_the_arm(tmp_path: Path, state: str) -> None:
    # The expedited card: the same phases, short enough for a test each.
    aborts: list[tuple[str, float]] = []

    async def operator(ex: Executive) -> None:
        await _abort_when_moving_in(ex, state, aborts)

    out = await insert_once(
        load_scenario("expedited"), out_dir=tmp_path / "runs", on_executive=operator, report=False
    )
    assert out.summary.state == "aborted" and out.summary.stopped_in == state, out.summary
    _decel_latencies(out, aborts)
    rec = read_record(out.record)
    assert rec.complete
    # The abort's stop, then the gripper's hold, and nothing else: it never opens on an abort.
    cmds = [(c["device"], c["command"]) for c in rec.topic("/commands")]
    last_stop = len(cmds) - 1 - cmds[::-1].index(("arm", "stop"))
    assert cmds[last_stop:] == [("arm", "stop"), ("gripper", "stop")], cmds[last_stop:]
