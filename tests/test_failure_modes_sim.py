"""Failure modes on the simulated cell, each with its parameter inside the bound and past it:
the same scenario and seeded draw inserts inside and fails, named, past it. Each case is one
trial of ``sdi trials --sweep`` (``sweep.run_cell_trial``: the cell's scenario, the draw, the
world's cause), picked where the sweeps (``bench/results/sweep-*.json``, seed 18) gave the
same outcome in every trial of the cell.

- **A stream ending at full speed** (issue #18 item 4, the expedited card's protective stops):
  timed at a flat rate, a servo stream ended at full speed and its closing ``stopl``
  decelerated the arm along its last joint velocity: the tool turned on past the path's end
  into the hole, and the fake controller's force limit (150 N, a UR's default) stopped it about
  30 ms into that stop. At twice the expedited rates with δ0 = 30 mm that was every trial, in
  tilt2. Streams now run from rest to rest (``motion.STREAM_RAMP_S``); with the ramp off the
  same trial ends in that stop, named with the controller's own reason.
- **Speed**: at four times the expedited rates (180 deg/s tilt, the UR10's wrist) the regrasp
  presses the card past the executive's 60 N limit (5 of 5); at twice them it inserts.
- **μ at B**: at 0.8 (the card's is 0.2) the tuck jams, the hole pushing back until the
  executive's 60 N limit ends it (8 of 8 over the two μ sweeps; the world's ``jammed`` in 7); at
  0.05-0.4 it inserts (16 of 16), at the card's own μ also ``test_run_sim.py``.

A trial whose simulated cell fell behind real time is the host's result, not the stack's
(``trials.void_reason``): it is skipped, named, never counted either way.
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


def _trial(scenario: str, cell: dict[str, Any], out: Path, key: str = "") -> dict[str, Any]:
    key = key or f"{scenario} {cell}"
    if key not in _runs:
        _runs[key] = run_cell_trial(scenario, cell, False, SEED, 0, str(out))
    t = _runs[key]
    if t.get("void"):
        pytest.skip(f"{key}: void trial ({t['void']})")
    return t


def _fault(t: dict[str, Any]) -> str:
    return f"{t['stopped_in']}: {t['fault']}"


def test_a_stream_from_rest_to_rest_inserts_at_twice_the_expedited_rates(tmp_path: Path) -> None:
    t = _trial("expedited", INSIDE, tmp_path)
    assert t["success"], _fault(t)


def test_a_stream_ending_at_full_speed_trips_the_controllers_force_limit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(motion, "STREAM_RAMP_S", 0.0)
    t = _trial("expedited", INSIDE, tmp_path, key="flat")
    assert not t["success"]
    assert t["stopped_in"] in ("tilt", "tilt2", "tuck"), _fault(t)
    assert t["fault"].startswith("ProtectiveStop") and "force limit" in t["fault"], _fault(t)


def test_four_times_the_expedited_rates_presses_past_the_limit_in_the_regrasp(
    tmp_path: Path,
) -> None:
    t = _trial("expedited", {"speed": 4.0, "delta0_mm": 30.0}, tmp_path)
    assert not t["success"]
    assert t["stopped_in"] == "regrasp" and t["fault"].startswith("ForceLimitExceeded"), _fault(t)


def test_a_high_friction_at_b_jams_the_tuck(tmp_path: Path) -> None:
    t = _trial("card", {"mu_b": 0.8}, tmp_path)
    assert not t["success"]
    # The executive's 60 N limit ends the tuck; the world names the jam when the hole's push
    # lasted its 0.2 s first (7 of the sweeps' 8 trials), and never another cause.
    assert t["stopped_in"] == "tuck" and t["fault"].startswith("ForceLimitExceeded"), _fault(t)
    assert t["cause"] in ("jammed", None), (_fault(t), t["cause_events"])
