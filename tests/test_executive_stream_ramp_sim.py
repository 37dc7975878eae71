"""The protective stop after a tilt's closing stop, reproduced and fixed on the simulated cell.

Timed at a flat rate, a servo stream ended at full speed, and its closing ``stopl`` decelerated
the arm along its last joint velocity: the tool turned on past the path's end, into the hole,
and the fake controller's force limit (150 N, a UR's default) stopped the arm about 30 ms into
that stop. The expedited card at twice its rates with δ0 = 30 mm did it in tilt2 in every
trial of the sweep (``docs/run.md``). Streams now run from rest to rest
(``motion.STREAM_RAMP_S``); with the ramp off the same run ends in that stop, named with the
controller's reason.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from sdi_hw.cli.insertion import insert_once
from sdi_hw.config import load_scenario
from sdi_hw.executive import motion

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]

#: Past the bound: the expedited card's rates doubled (90 / 64 / 60 deg/s), δ0 30 mm.
FAST = {"speeds": {"tilt_deg_s": 90.0, "regrasp_deg_s": 64.0, "tuck_deg_s": 60.0}}
FAST_PLAN = {"plan": {"delta0_mm": 30.0}}


def _fast_card():
    return load_scenario("expedited", {**FAST, **FAST_PLAN})


async def test_a_stream_that_ends_at_full_speed_trips_the_force_limit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(motion, "STREAM_RAMP_S", 0.0)
    out = await insert_once(_fast_card(), out_dir=tmp_path, report=False)
    s = out.summary
    assert not s.success and s.fault is not None
    assert s.fault["kind"] == "ProtectiveStop"
    assert "force limit" in s.fault["error"]  # the controller's own word, from its C153
    assert s.fault["state"] in ("tilt", "tilt2", "tuck")


async def test_a_stream_from_rest_to_rest_inserts_at_that_speed(tmp_path: Path) -> None:
    out = await insert_once(_fast_card(), out_dir=tmp_path, report=False)
    s = out.summary
    assert s.success, (s.state, s.fault, s.verdict)
    assert out.sim is not None and out.sim["world"]["part_inserted"]
