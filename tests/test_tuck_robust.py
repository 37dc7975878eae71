"""The dry cell's tuck against more pad friction than planned (the compliant tuck).

With ×1.11-1.15 the planned friction at B the part's end stuck on finger #2 and the
fixed-opening tuck pressed 77-91 N into the simulated dry cell (seed-1 trials #6, #9, #10).
Here a force-sensor double stands for that: while the fingers are at the planned opening the
reaction grows with the gripper's turn since the tuck started (B stuck), and it drops once the
fingers have opened ``free_after_mm`` beyond the plan (B slides).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from doubles import DoubleCell, FTDouble, ListSink, devices_for

from sdi_hw.config import load_scenario
from sdi_hw.executive.errors import ForceLimitExceeded
from sdi_hw.executive.options import CellOptions
from sdi_hw.executive.procedure import Procedure
from sdi_hw.executive.trajectory import to_matrix, to_ur
from sdi_hw.geometry import TaskFrame
from sdi_hw.planner import plan as make_plan


class StuckB(FTDouble):
    """Reaction ``n_per_deg`` per degree of the tool's turn since ``start`` while the fingers
    are narrower than ``free_mm``; 5 N once they are that wide (or never, for None)."""

    start_z: np.ndarray
    free_mm: float | None
    n_per_deg: float = 8.0

    def _force_base(self) -> np.ndarray:
        grip = self.gripper.width_mm
        if self.free_mm is not None and grip >= self.free_mm - 1e-6:
            return np.array([0.0, 0.0, 5.0])
        z = to_matrix(self.arm.tcp_pose())[:3, 2]
        turn = np.degrees(np.arccos(np.clip(z @ self.start_z, -1.0, 1.0)))
        return np.array([0.0, 0.0, 5.0 + self.n_per_deg * turn])


def _tuck_setup(free_after_mm: float | None, soft_n: float | None = None):
    over: dict = {"speeds": {"tuck_deg_s": 20}}
    if soft_n is not None:
        over["thresholds"] = {"tuck_soft_force_n": soft_n}
    sc = load_scenario("drycell", over)
    plan = make_plan(sc)
    tuck = [w for w in plan.path if w.primitive == "tuck"]
    # the dry cell's tuck keeps its opening (the fixed-opening tuck that gets the compliance)
    assert max(w.opening_mm for w in tuck) - min(w.opening_mm for w in tuck) < 0.5
    cell = DoubleCell(rate=2.0)
    dev = devices_for(cell)
    frame = TaskFrame.level((0.6, 0.0, 0.0), 0.0)
    start = plan.tcp_pose(tuck[0], frame)
    dev.arm._pose = list(map(float, to_ur(start)))
    dev.gripper.width_mm = tuck[0].opening_mm
    ft = StuckB(cell, dev.arm)
    ft.gripper, ft.start_z = dev.gripper, start[:3, 2]
    ft.free_mm = None if free_after_mm is None else tuck[0].opening_mm + free_after_mm
    dev = replace(dev, ft=ft)
    proc = Procedure(dev, sc, plan, options=CellOptions(), sink=ListSink())
    proc.learned.contact_frame = frame
    return proc, cell, tuck


async def test_a_stuck_b_is_freed_by_opening_the_fingers_instead_of_pushing_on():
    proc, cell, tuck = _tuck_setup(free_after_mm=2.0)
    await proc.tuck()
    # two reliefs of 1 mm (the first does not free B yet), then the tuck ends as planned
    widths = [a["width_mm"] for d, c, a in cell.calls if (d, c) == ("gripper", "move")]
    assert widths == pytest.approx([tuck[0].opening_mm + 1.0, tuck[0].opening_mm + 2.0])
    assert proc.learned.tuck_relief_mm == pytest.approx(2.0)
    last = to_matrix(proc.dev.arm.tcp_pose())
    assert np.allclose(last, proc.plan.tcp_pose(tuck[-1], proc._frame()), atol=1e-9)
    assert "stop" in cell.commands("arm")
    reliefs = [m for t, m in proc.sink.messages if t == "/log" and "relief" in m["message"]]
    assert len(reliefs) == 2 and all(40.0 < m["force_n"] <= 60.0 for m in reliefs)
    # each goes on from before where the arm stopped (θ falls along the tuck)
    assert all(m["resume_theta_deg"] > m["theta_deg"] for m in reliefs)


def test_the_dry_cell_opts_in_and_the_fixed_grasp_tuck_of_the_lego_does_not_need_to():
    assert 0 < load_scenario("drycell").thresholds.tuck_soft_force_n < 60.0
    assert load_scenario("lego").thresholds.tuck_soft_force_n == 0.0


async def test_without_the_soft_limit_the_stuck_tuck_hits_the_force_limit():
    # What the executive did before (one stream to the hard limit): the double does fault it.
    proc, cell, _ = _tuck_setup(free_after_mm=2.0, soft_n=0.0)
    with pytest.raises(ForceLimitExceeded):
        await proc.tuck()
    assert cell.commands("gripper") == []


async def test_a_tuck_that_stays_stuck_still_faults_at_the_force_limit():
    proc, cell, tuck = _tuck_setup(free_after_mm=None)
    with pytest.raises(ForceLimitExceeded):
        await proc.tuck()
    widths = [a["width_mm"] for d, c, a in cell.calls if (d, c) == ("gripper", "move")]
    opt = proc.opt
    n = round(opt.tuck_relief_max_mm / opt.tuck_relief_mm)
    assert widths == pytest.approx([tuck[0].opening_mm + k + 1.0 for k in range(n)])


async def test_a_free_tuck_does_not_touch_the_gripper():
    proc, cell, _ = _tuck_setup(free_after_mm=0.0)
    await proc.tuck()
    assert cell.commands("gripper") == []
    assert proc.learned.tuck_relief_mm == 0.0
