"""A failure mode on the simulated cell with its parameter inside the bound and past it: the
same scenario and seeded draw inserts inside and fails, named, past it. The case is one trial
of ``sdi trials --sweep`` (``sweep.run_cell_trial``: the cell's scenario, the draw, the world's
cause), picked where the sweeps (``bench/results/sweep-*.json``, seed 18) gave the same outcome
in every trial of the cell.

A stream ending at full speed (issue #18 item 4, the expedited card's protective stops): timed
at a flat rate, a servo stream ended at full speed and its closing ``stopl`` decelerated the
arm along its last joint velocity. The tool turned on past the path's end into the hole, and
the fake controller's force limit (150 N, a UR's default) stopped it about 30 ms into that
stop: at twice the expedited rates with δ0 = 30 mm in every trial, in tilt2. Streams now run
from rest to rest (``motion.STREAM_RAMP_S``); with the ramp off the same trial ends in that
stop, named with the controller's own reason.

The sweeps' other modes are figures of ``bench/``, not tests here (each costs a minute of CI's
25): four times the expedited rates presses the card past the 60 N limit in the regrasp (5 of
5, ``sweep-speed-delta0.json``), and μ at B = 0.8 jams the card's tuck (8 of 8 over two
sweeps, ``sweep-mu-b.json``; the world's ``jammed`` in 7). At the world's level: θ0 past the
window (``test_world_insertion.py``) and each of the world's causes (``test_causes.py``).

A trial whose simulated cell fell behind real time is the host's result, not the stack's
(``trials.void_reason``): it is run again, up to three runs, and fails, named, if every run
is void.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from sdi_hw.cli.sweep import run_cell_trial
from sdi_hw.executive import motion

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]

SEED = 18  # the sweeps' seed (docs/run.md)
INSIDE = {"speed": 2.0, "delta0_mm": 30.0}  # the expedited card at twice its rates
_runs: dict[str, dict[str, Any]] = {}


#: A void trial (the host fell behind real time) is run again, up to this many runs in all.
RUNS = 3


def _trial(scenario: str, cell: dict[str, Any], out: Path, key: str = "") -> dict[str, Any]:
    key = key or f"{scenario} {cell}"
    if key not in _runs:
        for _ in range(RUNS):
            _runs[key] = run_cell_trial(scenario, cell, False, SEED, 0, str(out))
            if not _runs[key].get("void"):
                break
    t = _runs[key]
    # Void every time: no verdict on the stack, but a host that cannot keep a simulated cell
    # in real time three runs running is a failure of this test's premise, not a pass.
    assert not t.get("void"), f"{key}: void in {RUNS} runs ({t['void']})"
    return t


def _fault(t: dict[str, Any]) -> str:
    return f"{t['stopped_in']}: {t['fault']}"


def test_a_stream_from_rest_to_rest_inserts_at_twice_the_expedited_rates(tmp_path: Path) -> None:
    """Twice the expedited rates is near the edge of what inserts (three times fails 2 in 10):
    one run of the full suite on session 16's clean clone faulted here on the 60 N limit in
    the tuck (107.5 N), its cell in real time, and the same trial alone then inserted. So two
    runs, of which one must insert; the ramp's effect is the pair: with it off, the controller's
    force-limit stop comes in every run (the next test)."""
    first = _trial("expedited", INSIDE, tmp_path)
    if first["success"]:
        return
    (tmp_path / "again").mkdir()
    again = _trial("expedited", INSIDE, tmp_path / "again", key="inside, again")
    assert again["success"], f"{_fault(first)}; again: {_fault(again)}"


def test_a_stream_ending_at_full_speed_trips_the_controllers_force_limit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(motion, "STREAM_RAMP_S", 0.0)
    t = _trial("expedited", INSIDE, tmp_path, key="flat")
    assert not t["success"]
    assert t["stopped_in"] in ("tilt", "tilt2", "tuck"), _fault(t)
    assert t["fault"].startswith("ProtectiveStop") and "force limit" in t["fault"], _fault(t)
