"""The continuous regrasp on the simulated cell, over the wire: the real UR driver's
``servo_follow`` against the fake controller and the real 2F driver's ``aim`` against the fake
gripper on its pty (``executive/streamed.py``; the A/B with figures is
``bench/regrasp_ab.py``)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from sdi_hw.cli.insertion import insert_once
from sdi_hw.config import load_scenario
from sdi_hw.executive.options import run_options
from sdi_hw.record import read_record

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]


async def test_the_expedited_card_inserts_with_a_continuous_regrasp(tmp_path: Path) -> None:
    # The expedited profile's own switch: its regrasp is in chunks by default.
    base = run_options()
    opt = dataclasses.replace(
        base, expedited=dataclasses.replace(base.expedited, regrasp_continuous=True)
    )
    out = await insert_once(load_scenario("expedited"), out_dir=tmp_path, options=opt, report=False)
    s = out.summary
    assert s.success, (s.state, s.fault, s.verdict)
    assert out.sim is not None and out.sim["world"]["part_inserted"]
    rec = read_record(out.record)
    states = list(
        zip(
            (m["to"] for m in rec.topic("/executive/state")),
            rec.times_s("/executive/state"),
            strict=True,
        )
    )
    t_regrasp = dict(states)["regrasp"]
    t_after = dict(states)["tilt2"]
    cmds = list(zip(rec.topic("/commands"), rec.times_s("/commands"), strict=True))
    in_regrasp = [c["command"] for c, t in cmds if t_regrasp <= t < t_after]
    assert in_regrasp.count("servo_follow") == 1 and "servo_path" not in in_regrasp
    assert "move" not in in_regrasp  # the gripper's targets were aimed, not waited on
    aims = [t for t in rec.times_s("/gripper/aim") if t_regrasp <= t < t_after]
    assert len(aims) > 10
