"""Fidelity of the MuJoCo world on the paper's procedure, driven directly (manual mode).

The world is driven the way the procedure drives the cell: pick the card from its holder at δ0
(its top edge found by force), carry it over the hole, touch the floor and slide to the corner
wall (by force), then follow the planner's path: tilt to θ0, regrasp to 90° − ε1, tilt to ε2,
tuck, open. Only the outcome is read from ground truth.
"""

from __future__ import annotations

import numpy as np
import pytest

from sdi_hw.config import load_scenario
from sdi_hw.fakes.world import drive
from sdi_hw.fakes.world.mujoco_world import MujocoWorld
from sdi_hw.planner import plan

#: The part's angle must track the planned θ this closely at the end of each primitive (deg):
#: the weld and pads are compliant, and the card's end rides the corner wall.
THETA_TRACK_DEG = 1.5
#: The paper aborts beyond 60 N (Thresholds.max_force_n); the world must stay under it on a
#: feasible plan, the tuck included (finger #2 backs off as the card's end slides down it).
THETA0_80_CAUSE = "slid at G"  # the card slides off G when the regrasp loses closure
MAX_FORCE_N = 60.0


def part_theta_deg(world: MujocoWorld, frame) -> float:
    u = world.part_pose()[:3, 2]
    return float(np.degrees(np.arctan2(u @ frame.wall_dir, u @ frame.floor_dir)))


@pytest.mark.slow
def test_card_along_the_planners_path_ends_inserted() -> None:
    p = plan(load_scenario("card"))
    assert p.feasible, p.reason
    world = MujocoWorld("card")
    delta0 = p.delta0_mm / 1000
    drive.pick(world, delta0)
    frame = drive.contact_corner(world, delta0)
    # The corner found by force is the true corner, within the pads' and weld's compliance.
    assert np.linalg.norm(frame.origin - world.scene.task_frame.origin) < 0.001
    for primitive in ("tilt", "regrasp", "tilt2", "tuck"):
        seg = [w for w in p.path if w.primitive == primitive]
        peak = drive.drive_waypoints(world, frame, seg)
        snap = world.snapshot()
        assert snap.part_grasped or primitive == "tuck", primitive
        assert part_theta_deg(world, frame) == pytest.approx(
            seg[-1].theta_deg, abs=THETA_TRACK_DEG
        ), primitive
        assert peak < MAX_FORCE_N, primitive
        assert "hole_floor-part" in snap.contacts, primitive
    drive.release(world, p.path[-1].opening_mm / 1000)
    snap = world.snapshot()
    assert snap.part_inserted and not snap.part_dropped and not snap.part_grasped
    assert snap.contacts == ["hole_floor-part"]


@pytest.mark.slow
@pytest.mark.parametrize(("theta0_deg", "inserted"), [(30.0, True), (80.0, False)])
def test_theta0_far_too_large_for_the_friction_does_not_end_inserted(
    theta0_deg: float, inserted: bool
) -> None:
    """The same kinematics, the paper's θ0 = 30° beside θ0 = 80° (θ_u is about 50°)."""
    sc = load_scenario("card", {"plan": {"theta0_deg": theta0_deg}})
    p = plan(sc)
    assert p.feasible == inserted  # the planner refuses 80°; drive it anyway
    world = MujocoWorld(sc)
    poses = drive.paper_path(
        np.radians(theta0_deg),
        p.delta0_mm / 1000,
        np.radians(p.eps1_deg),
        np.radians(p.eps2_deg),
    )
    result = drive.run_insertion(world, poses)
    assert result.inserted == inserted
    assert result.dropped != inserted  # at 80° the card leaves the hand during the regrasp
    # The world's cause (fakes/world/causes.py): none at 30°; at 80°, what lost the card.
    cause = world.cause_report(result.inserted, result.dropped)["cause"]
    assert cause == (None if inserted else THETA0_80_CAUSE), world.cause_report(False)


@pytest.mark.slow
@pytest.mark.parametrize(("theta0_deg", "palm_hits"), [(26.0, False), (20.0, True)])
def test_a_tilt_below_the_palms_bound_drives_the_palm_into_the_rim(
    theta0_deg: float, palm_hits: bool
) -> None:
    """The expedited card (held 20 mm from its end): the planner's θ_ℓ is where the palm's
    edge meets the surface round the hole (23.1°, ``mechanics.bounds.theta_palm``). Tilted to
    26° the palm stays clear; to 20° (past the window, run anyway) it is pressed into the rim
    (issue 18's θ0 sweep: 0/5 at 20°, the controller's 150 N force limit at the tilt's end)."""
    sc = load_scenario("expedited", {"plan": {"theta0_deg": theta0_deg}})
    p = plan(sc, beyond_window=True)
    assert (p.theta_l_deg < theta0_deg) != palm_hits, p.theta_l_deg
    world = MujocoWorld(sc)
    drive.pick(world, p.delta0_mm / 1000)
    frame = drive.contact_corner(world, p.delta0_mm / 1000)
    peak = drive.drive_waypoints(world, frame, [w for w in p.path if w.primitive == "tilt"])
    contacts = world.snapshot().contacts
    assert any("palm" in c for c in contacts) == palm_hits, contacts
    assert (peak > MAX_FORCE_N) == palm_hits, peak
