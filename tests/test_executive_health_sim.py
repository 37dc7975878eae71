"""Issue 16's two failures through ``sdi run --faults`` on the simulated cell (a child ``sdi
sim``, the real drivers over the wire): the FT 300 unplugged 2 s after the grasp, and the part
slipping out of the fingers on the way to the hole, each fault the run where it happens — named
("FT 300 stream lost", "part lost"), the arm stopped, the record complete — not at a later
state (they faulted at contact G before the health watcher; the issue's 4 s and 12 s after the
grasp were in the approach and at contact G then, and are past contact G now that the steps
before it take 15 s, not 29 s).

Timings (fault → fault raised, → arm decelerating) are ``bench/health.py``'s; here the name, the
state and the order of events.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from sdi_hw.cli.insertion import RunOutcome, insert_once
from sdi_hw.config import load_scenario
from sdi_hw.record import read_record

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]


def faults_file(tmp_path: Path, device: str, hook: str, when: str) -> Path:
    """One fault, fired ``when`` (a faults file's trigger keys, e.g. ``on = "part_grasped"``
    and ``delay_s``)."""
    p = tmp_path / "faults.toml"
    p.write_text(f'[[fault]]\n{when}\ndevice = "{device}"\nhook = "{hook}"\n')
    return p


async def run_with(tmp_path: Path, device: str, hook: str, when: str) -> RunOutcome:
    return await insert_once(
        load_scenario("card"),
        out_dir=tmp_path / "runs",
        faults=str(faults_file(tmp_path, device, hook, when)),
        report=False,
    )


def timeline(rec: Any) -> list[tuple[float, str]]:
    """(time, state entered) from the record."""
    return [
        (t, m["to"])
        for m, t in zip(rec.topic("/executive/state"), rec.times_s("/executive/state"), strict=True)
    ]


def assert_stopped_after_the_fault(out: RunOutcome, rec: Any) -> float:
    """The fault's log, then the arm's stop and the gripper's hold; the controller started no
    motion after it. The fault's time (record clock)."""
    logs = list(zip(rec.topic("/log"), rec.times_s("/log"), strict=True))
    t_fault = next(t for m, t in logs if m["message"].startswith("fault in "))
    cmds = [
        ((m["device"], m["command"]), t)
        for m, t in zip(rec.topic("/commands"), rec.times_s("/commands"), strict=True)
        if t >= t_fault
    ]
    assert [c for c, _ in cmds[:2]] == [("arm", "stop"), ("gripper", "stop")], cmds
    assert out.sim is not None
    # The controller's events are stamped on the monotonic clock; the record's on the epoch.
    # The stop is the last command: nothing after it may have started a motion.
    kinds = [e["kind"] for e in out.sim["ur_events"]]
    last_start = max((i for i, k in enumerate(kinds) if k == "motion_start"), default=-1)
    assert any(k in ("decel_start", "at_rest", "motion_end") for k in kinds[last_start + 1 :])
    return t_fault


async def test_ft300_unplugged_after_the_grasp_faults_before_contact_g(tmp_path: Path) -> None:
    out = await run_with(tmp_path, "ft300", "unplug", 'on = "part_grasped"\ndelay_s = 2.0')
    s = out.summary
    assert s.state == "fault", s
    assert s.fault is not None and s.fault["kind"] == "FTStreamLost", s.fault
    assert s.fault["error"].startswith("FT 300 stream lost"), s.fault
    assert s.fault["readings"]["device"] == "FT 300"
    rec = read_record(out.record)
    assert rec.complete
    states = [st for _, st in timeline(rec)]
    assert "contact_g" not in states, states
    assert s.stopped_in in ("grasp", "locate_hole", "approach") and states[-1] == "fault"
    assert_stopped_after_the_fault(out, rec)


async def _part_lost_where_it_happens(tmp_path: Path, when: str) -> RunOutcome:
    out = await run_with(tmp_path, "gripper", "slip_part", when)
    s = out.summary
    assert s.state == "fault", s
    assert s.fault is not None and s.fault["kind"] == "PartLost", s.fault
    assert s.fault["error"].startswith("part lost"), s.fault
    assert out.sim is not None
    rec = read_record(out.record)
    assert rec.complete
    assert_stopped_after_the_fault(out, rec)
    # Where it happens: the run faulted in the state it was in when the slip fired (the
    # simulated cell says when, on the monotonic clock the state changes carry), and went no
    # further (before the watcher: at contact G, seconds later).
    t_slip = next(f["t"] for f in out.sim["faults_fired"] if f["hook"] == "slip_part")
    tl = [(float(m["t_s"]), m["to"]) for m in rec.topic("/executive/state")]
    at_slip = [st for t, st in tl if t <= t_slip][-1]
    assert at_slip == s.stopped_in, (at_slip, s.stopped_in, tl)
    assert tl[-1][1] == "fault" and tl[-2][1] == s.stopped_in, tl
    return out


async def test_part_slipping_on_the_way_to_the_hole_faults_part_lost_there(tmp_path: Path) -> None:
    """It falls out of the fingers: the 2F's position and object status show it."""
    out = await _part_lost_where_it_happens(tmp_path, 'on_state = "approach"\ndelay_s = 0.3')
    assert out.sim is not None and out.sim["world"]["part_grasped"] is False


async def test_part_slipping_at_contact_g_faults_part_lost_there(tmp_path: Path) -> None:
    """It drops the approach's clearance onto the hole's floor and stands there between the
    pads, which still touch it (the world's ``part_grasped``), the opening unchanged: the 2F
    reports its object held, and only its weight gone from the wrist shows it, when the search
    down to the floor ends untripped (``executive.weight``)."""
    out = await _part_lost_where_it_happens(tmp_path, 'on_state = "contact_g"\ndelay_s = 0.2')
    assert out.summary.fault is not None
    assert "the part's weight (0.20 N) has left the wrist" in out.summary.fault["error"]
