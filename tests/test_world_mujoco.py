"""The MuJoCo world: wrench sign and weight, fingers, pushing, tags, inputs, modes, contact file."""

from __future__ import annotations

import asyncio
import threading
from pathlib import Path

import numpy as np
import pytest

from sdi_hw.errors import ConfigError
from sdi_hw.fakes.world import drive
from sdi_hw.fakes.world.base import CellWorld
from sdi_hw.fakes.world.contact import load_contact_params
from sdi_hw.fakes.world.errors import WorldError, WorldInputError
from sdi_hw.fakes.world.mujoco_world import MujocoWorld
from sdi_hw.geometry import invert, rotation_about_axis, se3

G = 9.81
#: Averaging window for still readings (s): the soft contacts settle within ~50 ms.
STILL_S = 0.2
#: Wall-clock bound on waits for the stepping thread (s): generous, the other core may be busy.
WAIT_S = 10.0


def still_wrench(world: MujocoWorld, seconds: float = STILL_S) -> np.ndarray:
    samples = []
    for _ in range(round(seconds / world.timestep_s)):
        world.step_for(world.timestep_s)
        samples.append(world.wrist_wrench())
    return np.mean(samples, axis=0)


@pytest.fixture
def world() -> MujocoWorld:
    return MujocoWorld("card")


def test_is_a_cell_world(world: MujocoWorld) -> None:
    assert isinstance(world, CellWorld)


def test_tool_pointing_down_reads_its_weight_as_plus_fz(world: MujocoWorld) -> None:
    world.step_for(0.3)
    w = still_wrench(world)
    m = world.scene.tool_mass_kg
    assert w[2] == pytest.approx(m * G, abs=0.01)
    assert np.abs(w[[0, 1, 3, 4, 5]]).max() < 0.01


def test_tool_pointing_sideways_reads_weight_and_moment_about_the_sensor(
    world: MujocoWorld,
) -> None:
    # Tool axis horizontal along base +x: flange z = +x, x = +z (up), y = −y (right-handed).
    t = se3(np.column_stack([(0, 0, 1.0), (0, -1.0, 0), (1.0, 0, 0)]), (0.3, -0.25, 0.4))
    drive.move_tcp(world, t @ world.scene.t_flange_tcp)
    world.step_for(0.5)
    w = still_wrench(world)
    m = world.scene.tool_mass_kg
    # Gravity (base −z) is flange −x: the load on the sensor is Fx = −m·g, nothing along z.
    assert w[0] == pytest.approx(-m * G, abs=0.02)
    assert abs(w[2]) < 0.02
    # Its moment about the sensor origin: r_com × F with r_com the tool's centre of mass (on
    # the tool axis, +z) and F along −x, so M_y = z_com · Fx.
    com = world.data.subtree_com[world.model.body("tool").id]
    z_com = float((invert(world.tool_pose()) @ np.append(com, 1.0))[2])
    assert 0.05 < z_com < 0.15  # between the palm and the pads
    assert w[4] == pytest.approx(z_com * w[0], abs=0.005)
    assert abs(w[3]) < 0.01 and abs(w[5]) < 0.01


def test_grasped_part_adds_its_weight(world: MujocoWorld) -> None:
    sc = world.scene.scenario
    before = still_wrench(world)[2]
    drive.pick(world, sc.plan.delta0_mm / 1000)
    up = world.flange_pose() @ world.scene.t_flange_tcp
    up[2, 3] += 0.08
    drive.move_tcp(world, up, speed_m_s=0.05)
    world.step_for(0.3)
    snap = world.snapshot()
    assert snap.part_grasped and not snap.part_dropped
    assert snap.t_base_part[2, 3] > 0.05  # lifted out of the holder
    after = still_wrench(world)[2]
    assert after - before == pytest.approx(sc.part.mass_kg * G, abs=0.01)


def test_fingers_stop_on_the_part_and_close_empty_at_the_2f_speed(world: MujocoWorld) -> None:
    # Empty hand: from 85 mm open to closed at 150 mm/s takes 0.57 s (simulated).
    world.set_finger_target(0.0)
    world.step_for(0.3)
    mid = world.finger_opening()
    assert 0.085 - 0.15 * 0.3 - 0.003 < mid < 0.085 - 0.15 * 0.3 + 0.003
    world.step_for(0.5)
    assert world.finger_opening() < 0.0005
    # On the part: the pads stop at its thickness (less a few tenths of pad compliance).
    world2 = MujocoWorld("card")
    drive.pick(world2, 0.04)
    thick = world2.scene.part_dims_m[0]
    assert thick - 0.0006 < world2.finger_opening() <= thick + 1e-5


def test_grip_force_limit_is_the_2f_85s(world: MujocoWorld) -> None:
    drive.pick(world, 0.04)
    force = -float(world.data.actuator_force[0])
    assert force == pytest.approx(world.scene.params.fingers.max_force_n, rel=0.02)
    world.set_finger_force(50.0)
    world.step_for(0.2)
    assert -float(world.data.actuator_force[0]) == pytest.approx(50.0, rel=0.02)


def _push_curve(world: MujocoWorld, depths_m: np.ndarray) -> tuple[np.ndarray, float]:
    """Hold the card upright, touch the hole floor, push down by each depth: Fz readings."""
    drive.pick(world, world.scene.scenario.plan.delta0_mm / 1000)
    hole = world.scene.task_frame
    length = world.scene.part_dims_m[2]
    lifted = world.flange_pose() @ world.scene.t_flange_tcp
    lifted[2, 3] += 0.1
    drive.move_tcp(world, lifted)
    tcp = drive.planar_tcp_pose(hole, (0.05, length - 0.04 + 0.01), -np.pi / 2)
    drive.move_tcp(world, tcp)
    free = still_wrench(world)[2]
    drive.guarded_move(world, (0, 0, -1), 0.3, speed_m_s=0.002)
    touch = world.flange_pose()
    readings = []
    for d in depths_m:
        target = touch.copy()
        target[2, 3] -= d
        drive.move_tcp(world, target @ world.scene.t_flange_tcp, speed_m_s=0.002)
        readings.append(still_wrench(world, 0.1)[2])
    return np.array(readings), free


def test_pushing_the_tip_onto_the_floor_raises_the_force_smoothly(world: MujocoWorld) -> None:
    depths = np.linspace(0.0, 0.0012, 13)
    fz, free = _push_curve(world, depths)
    push = free - fz  # the floor's push on the part, seen through the tool (N)
    steps = np.diff(push)
    assert (steps > 0).all(), f"force did not rise with every push step: {push.round(2)}"
    assert push[-1] > 20.0  # a millimetre is a hard push with a stiff arm
    # Smooth: a near-constant stiffness, no jump or plateau (stick-slip, a pad slipping).
    assert steps.max() < 2.0 * np.median(steps)
    assert steps.min() > 0.4 * np.median(steps)
    snap = world.snapshot()
    assert snap.part_grasped and "hole_floor-part" in snap.contacts


def test_tags_sit_on_the_part_and_beside_the_hole_and_follow_the_part(
    world: MujocoWorld,
) -> None:
    tags = {t.name: t for t in world.tagged_bodies()}
    part, hole = tags["part"], tags["hole"]
    assert (part.tag_id, hole.tag_id) == (1, 2)
    t_pt = invert(world.part_pose()) @ part.t_base_tag
    thick, width, length = world.scene.part_dims_m
    # On the part's upper (−x) face, z out of the printed face (docs/camera.md), inside it.
    assert t_pt[0, 3] == pytest.approx(-thick / 2, abs=1e-3)
    np.testing.assert_allclose(t_pt[:3, 2], (-1, 0, 0), atol=1e-9)
    assert abs(t_pt[1, 3]) + part.size_m / 2 <= width / 2
    assert 0 < t_pt[2, 3] < length
    t_ht = invert(world.hole_pose()) @ hole.t_base_tag
    np.testing.assert_allclose(t_ht[:3, 2], (0, 0, 1), atol=1e-9)  # faces out of the hole
    assert t_ht[2, 3] == pytest.approx(world.scene.hole_dims_m[2], abs=1e-3)  # on the rim
    drive.pick(world, 0.04)
    up = world.flange_pose() @ world.scene.t_flange_tcp
    up[2, 3] += 0.05
    drive.move_tcp(world, up)
    moved = {t.name: t for t in world.tagged_bodies()}["part"]
    np.testing.assert_allclose(invert(world.part_pose()) @ moved.t_base_tag, t_pt, atol=1e-9)
    assert moved.t_base_tag[2, 3] > part.t_base_tag[2, 3] + 0.04


def test_camera_rides_on_the_tool(world: MujocoWorld) -> None:
    world.step_for(0.1)
    cam = world.camera_pose()
    np.testing.assert_allclose(
        invert(world.tool_pose()) @ cam, world.scene.layout.cam_in_flange, atol=1e-9
    )


def test_gripper_follows_the_flange_through_the_weld_not_by_teleport(world: MujocoWorld) -> None:
    start = world.flange_pose()
    target = start.copy()
    target[:3, :3] = rotation_about_axis((0, 1, 0), 0.3) @ start[:3, :3]
    target[:3, 3] += (0.02, 0.0, -0.03)
    world.set_flange_pose(target)
    world.step_for(world.timestep_s)
    # One step after a 36 mm jump the physics tool has only started to move ...
    lag = np.linalg.norm(world.tool_pose()[:3, 3] - target[:3, 3])
    assert lag > 0.01
    world.step_for(0.3)
    # ... and settles onto the command, sagging under its weight by well under a millimetre.
    np.testing.assert_allclose(world.tool_pose()[:3, 3], target[:3, 3], atol=2e-4)
    np.testing.assert_allclose(world.tool_pose()[:3, :3], target[:3, :3], atol=1e-3)
    np.testing.assert_allclose(world.flange_pose(), target)


@pytest.mark.parametrize(
    "bad",
    [
        np.eye(3),
        np.full((4, 4), np.nan),
        np.diag([2.0, 1.0, 1.0, 1.0]),
        np.diag([1.0, 1.0, -1.0, 1.0]),  # a reflection
    ],
)
def test_malformed_flange_pose_is_rejected_and_the_last_one_kept(
    world: MujocoWorld, bad: np.ndarray
) -> None:
    before = world.flange_pose()
    with pytest.raises(WorldInputError):
        world.set_flange_pose(bad)
    np.testing.assert_array_equal(world.flange_pose(), before)


def test_non_finite_opening_is_rejected_and_out_of_range_clamped(world: MujocoWorld) -> None:
    with pytest.raises(WorldInputError, match="finite"):
        world.set_finger_target(float("nan"))
    world.set_finger_target(1.0)
    world.step_for(0.2)
    assert world.finger_opening() == pytest.approx(0.085, abs=1e-4)


def test_contact_file_errors_name_the_key(tmp_path: Path) -> None:
    good = (Path(__file__).parents[1] / "fakes" / "world" / "contact.toml").read_text()
    bad = tmp_path / "c.toml"
    bad.write_text(good.replace("timestep_s = 0.002", "timestep_s = 0.01"))
    with pytest.raises(ConfigError, match=r"option\.timestep_s"):
        load_contact_params(bad)
    bad.write_text(good.replace("solref = [0.004, 1.0]", "solref = [0.001, 1.0]"))
    with pytest.raises(ConfigError, match=r"contact\.solref.*2 \* option\.timestep_s"):
        load_contact_params(bad)
    bad.write_text(good + "\nbogus = 1\n")
    with pytest.raises(ConfigError, match=r"unknown key 'friction\.bogus'"):
        load_contact_params(bad)
    with pytest.raises(ConfigError, match="cannot read"):
        load_contact_params(tmp_path / "missing.toml")


def test_every_scenario_builds_and_holds_its_tool_still() -> None:
    from sdi_hw.config import scenario_names

    for name in scenario_names():
        w = MujocoWorld(name)
        w.step_for(0.2)
        assert w.wrist_wrench()[2] == pytest.approx(w.scene.tool_mass_kg * G, abs=0.02), name
        snap = w.snapshot()
        assert not (snap.part_dropped or snap.part_inserted or snap.part_grasped), name


async def test_real_time_stepping_runs_in_its_own_thread_and_stops_cleanly() -> None:
    world = MujocoWorld("card")
    loop_thread = threading.get_ident()
    world.start()
    try:
        with pytest.raises(WorldError, match="manual mode"):
            world.step_for(0.01)
        with pytest.raises(WorldError, match="already"):
            world.start()
        # The event loop only copies under a lock; waiting for steps goes to a thread.
        target = world.flange_pose()
        target[2, 3] -= 0.01
        world.set_flange_pose(target)
        async with asyncio.timeout(WAIT_S):
            ok = await asyncio.to_thread(world.wait_steps, 150, WAIT_S)
        assert ok
        assert world.stats().realtime and world.stats().steps >= 150
        assert world.snapshot().time_s >= 150 * world.timestep_s - 1e-9
        assert abs(world.tool_pose()[2, 3] - target[2, 3]) < 1e-3
        assert threading.get_ident() == loop_thread
    finally:
        world.stop()
    assert not world.stats().realtime
    t = world.snapshot().time_s
    world.step_for(0.01)  # manual mode again after stop
    assert world.snapshot().time_s > t
    world.stop()  # idempotent


def test_slip_fault_drops_a_held_part_and_pads_get_their_friction_back(
    world: MujocoWorld,
) -> None:
    drive.pick(world, 0.04)
    up = world.flange_pose() @ world.scene.t_flange_tcp
    up[2, 3] += 0.08
    drive.move_tcp(world, up)
    mu = world.model.geom_friction[[world._g_pad1, world._g_pad2], 0].copy()
    assert world.snapshot().part_grasped
    world.slip_part()
    world.step_for(0.5)
    snap = world.snapshot()
    assert not snap.part_grasped and snap.part_dropped and not snap.part_inserted
    assert snap.t_base_part[2, 3] < 0.01  # it fell back out of the hand
    np.testing.assert_array_equal(world.model.geom_friction[[world._g_pad1, world._g_pad2], 0], mu)


def test_opening_the_hand_on_the_holder_is_a_release_not_a_drop(world: MujocoWorld) -> None:
    drive.pick(world, 0.04)
    drive.set_opening(world, 0.03)
    world.step_for(0.2)
    snap = world.snapshot()
    assert not snap.part_grasped and not snap.part_dropped  # back in its holder
