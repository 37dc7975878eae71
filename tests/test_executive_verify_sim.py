"""The verified end on the simulated cell (a child ``sdi sim``, the real drivers over the wire):
a part knocked out of its pocket in the world just after the release (``world.knock_part_out``
on ``part_released``) ends ``unverified`` -- by what the camera sees of the two tags, not by
the world's truth. The good case, an insertion that ends ``done`` with the last look's
confirmation, is ``tests/test_run_cli.py``'s ``sdi run`` on the card (one full insertion
fewer in the suite), so the check cannot pass by calling every run one or the other."""

from __future__ import annotations

from pathlib import Path

import pytest

from sdi_hw.cli.insertion import insert_once
from sdi_hw.config import load_scenario
from sdi_hw.record import read_record

pytestmark = [pytest.mark.slow, pytest.mark.timeout(400)]


async def test_a_part_knocked_out_after_the_release_ends_unverified(tmp_path: Path) -> None:
    faults = tmp_path / "faults.toml"
    faults.write_text(
        '[[fault]]\non = "part_released"\ndevice = "world"\nhook = "knock_part_out"\n'
    )
    # The expedited card: the same phases to the release and the same last look, sooner.
    out = await insert_once(
        load_scenario("expedited"), out_dir=tmp_path / "runs", faults=str(faults), report=False
    )
    s = out.summary
    assert s.state == "unverified" and not s.success, (s.state, s.fault, s.verdict)
    assert s.fault is None and s.verdict is not None
    # The camera saw the part, beside its pocket: the verdict is its position, not a tag lost.
    assert s.verdict["reason"].startswith("the part is not in its pocket"), s.verdict
    assert s.verdict["measured"]["outside_mm"] > 20.0
    assert out.sim is not None and not out.sim["world"]["part_inserted"]
    assert [f["hook"] for f in out.sim["faults_fired"]] == ["knock_part_out"]
    rec = read_record(out.record)
    assert rec.complete and rec.topic("/executive/summary")[-1]["state"] == "unverified"
    states = [m["to"] for m in rec.topic("/executive/state")]
    assert states[-3:] == ["release", "verify", "unverified"]
