"""The world's side of the verified end and of a timed slip: ``knock_part_out`` takes an inserted
part out of its pocket (the executive's last look must then say so), and ``part_grasped`` means
a grasp, not closed fingertips pressed on the part's top edge (the grasp's edge search)."""

from __future__ import annotations

import asyncio

import mujoco
import numpy as np
import pytest
from test_camera_helpers import LENS, WAIT_S

from sdi_hw.config.camera import CameraConfig, TagLayout
from sdi_hw.drivers.camera.camera import Camera
from sdi_hw.drivers.camera.locate import TagLocator
from sdi_hw.executive.placed import pocket_verdict
from sdi_hw.fakes.webcam.fake import WebcamFake
from sdi_hw.fakes.webcam.render import RenderSettings
from sdi_hw.fakes.webcam.scene import aim_at_tag
from sdi_hw.fakes.world import drive, verdicts
from sdi_hw.fakes.world.mocap import mat_quat
from sdi_hw.fakes.world.mujoco_world import MujocoWorld
from sdi_hw.geometry import invert, matrix_to_pose, se3
from sdi_hw.planner import plan

#: The simulated cell's view of the hole (``fakes.cell.VIEWS``: 0.4 m, tilt 30°, azimuth 30°)
#: and the time for the tool to get there and settle (s simulated).
HOLE_VIEW = (0.4, 30.0, 30.0)
SETTLE_S = 1.5


def press_closed_fingers_on_the_top_edge(world: MujocoWorld) -> None:
    """What the grasp's edge search does: closed fingertips down onto the part until 3 N."""
    home = world.scene.t_base_part_home
    length = world.scene.part_dims_m[2]
    drive.set_opening(world, 0.0)
    drive.move_tcp(world, drive.tool_down(home[0, 3], home[1, 3], home[2, 3] + length + 0.03))
    drive.guarded_move(world, (0, 0, -1), 3.0)
    world.step_for(0.2)


def test_closed_fingertips_on_the_top_edge_are_no_grasp() -> None:
    world = MujocoWorld("card")
    press_closed_fingers_on_the_top_edge(world)
    snap = world.snapshot()
    pads = {c for c in snap.contacts if "part" in c and "pad" in c}
    assert len(pads) == 2, snap.contacts  # both pads touch the part ...
    assert not snap.part_grasped  # ... but do not hold it


def test_without_the_opening_rule_the_top_edge_read_as_a_grasp(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The rule is what tells them apart (the event fired there before it)."""
    monkeypatch.setattr(verdicts, "GRASP_MIN_OPENING_FRACTION", 0.0)
    world = MujocoWorld("card")
    press_closed_fingers_on_the_top_edge(world)
    assert world.snapshot().part_grasped


def test_a_real_grasp_still_counts() -> None:
    world = MujocoWorld("card")
    drive.pick(world, 0.04)  # raises unless part_grasped
    assert world.snapshot().part_grasped


def test_knock_part_out_moves_the_part_over_the_wall_at_the_next_step() -> None:
    world = MujocoWorld("card")
    world.step_for(0.2)  # the part settles in its holder
    before = world.part_pose()
    world.knock_part_out()
    world.step_for(world.timestep_s)
    after = world.part_pose()
    hole = world.scene.t_base_hole
    _, w_h, depth = world.scene.hole_dims_m
    _, w_p, _ = world.scene.part_dims_m
    shift = invert(hole)[:3, :3] @ (after[:3, 3] - before[:3, 3])
    np.testing.assert_allclose(shift, [0.0, (w_h + w_p) / 2 + 0.005, depth + 0.001], atol=2e-4)
    np.testing.assert_allclose(after[:3, :3], before[:3, :3], atol=1e-3)


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_an_inserted_card_knocked_out_lies_on_the_rim_not_inserted() -> None:
    world = MujocoWorld("card")
    p = plan(world.scene.scenario)
    assert p.feasible, p.reason
    result = drive.run_insertion(world, drive.poses_from_plan(p))
    assert result.inserted and not result.dropped
    # The hand away first (the executive's retreat), then the knock.
    up = world.flange_pose() @ world.scene.t_flange_tcp
    up[2, 3] += 0.05
    drive.move_tcp(world, up)
    world.knock_part_out()
    world.step_for(0.5)
    snap = world.snapshot()
    assert not snap.part_inserted and not snap.part_grasped and snap.part_dropped
    local = invert(world.scene.t_base_hole) @ snap.t_base_part
    _, w_h, depth = world.scene.hole_dims_m
    t = world.scene.part_dims_m[0]
    assert local[1, 3] > w_h / 2  # beyond the +y wall
    assert depth - 0.001 < local[2, 3] < depth + t + 0.002  # lying on its top


def lay_in_pocket(world: MujocoWorld, from_g_m: float = 0.0005) -> None:
    """Put the part in its pocket, lying on the floor, its tagged (upper) face up, its lower
    end ``from_g_m`` from G (a test's shortcut to an inserted part)."""
    t = world.scene.part_dims_m[0]
    length = world.scene.part_dims_m[2]
    # World part frame: origin at the lower tip's centre, z along the part, the tagged face -x.
    r = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    part = world.scene.t_base_hole @ se3(r, (from_g_m, 0.0, t / 2))
    body = part @ se3(None, (0.0, 0.0, length / 2))
    q = world._q_part
    world.data.qpos[q : q + 3] = body[:3, 3]
    world.data.qpos[q + 3 : q + 7] = mat_quat(body[:3, :3])
    world.data.qvel[world._v_part : world._v_part + 6] = 0.0
    mujoco.mj_forward(world.model, world.data)
    world.step_for(0.3)


def camera_config(world: MujocoWorld, url: str) -> CameraConfig:
    """As the simulated cell writes it: the part's tag gives the executive's part frame."""
    scene, lay = world.scene, world.scene.layout
    length = scene.part_dims_m[2]
    body_in_part = se3(np.diag([-1.0, -1.0, 1.0]), (0.0, 0.0, length))
    return CameraConfig(
        source=url,
        intrinsics=LENS,
        cam_in_flange=tuple(matrix_to_pose(lay.cam_in_flange)),  # type: ignore[arg-type]
        part_tag=TagLayout(
            tag_id=lay.part_tag_id,
            size_m=lay.part_tag_size_m,
            body_in_tag=tuple(matrix_to_pose(invert(scene.t_part_tag) @ body_in_part)),  # type: ignore[arg-type]
        ),
        hole_tag=TagLayout(
            tag_id=lay.hole_tag_id,
            size_m=lay.hole_tag_size_m,
            body_in_tag=tuple(matrix_to_pose(invert(scene.t_hole_tag))),  # type: ignore[arg-type]
        ),
        stall_timeout_s=1.0,
        open_timeout_s=2.0,
    )


async def last_look(world: MujocoWorld) -> tuple[object, object]:
    distance, tilt, azimuth = HOLE_VIEW
    aim_at_tag(world, "hole", distance, tilt_deg=tilt, azimuth_deg=azimuth)
    world.step_for(SETTLE_S)
    flange = world.flange_pose()
    fake = WebcamFake(world, RenderSettings.from_intrinsics(LENS), fps=15.0).start()
    try:
        async with asyncio.timeout(WAIT_S), Camera(camera_config(world, fake.url)) as cam:
            async with TagLocator(cam, flange_pose_at=lambda _t: flange) as loc:
                return await loc.locate_placed(5)
    finally:
        fake.stop()


@pytest.mark.parametrize("name", ["card", "lid"])
async def test_the_last_look_sees_the_part_in_its_pocket_and_knocked_out(name: str) -> None:
    """From the hole's view the camera sees the part's tag beside the hole's: in the pocket it
    confirms it (and the world agrees), knocked onto the rim it does not (nor does the world)."""
    world = MujocoWorld(name)
    sc = world.scene.scenario
    lay_in_pocket(world)
    assert world.snapshot().part_inserted
    part, hole = await last_look(world)
    assert part.seen and hole.seen, (part.reason, hole.reason)
    v = pocket_verdict(sc, hole.t_base_body, part.t_base_body)
    assert v.confirmed, v
    assert abs(v.measured["part_in_hole_mm"][1]) < 1.0  # across the pocket: on its middle
    world.knock_part_out()
    world.step_for(0.5)
    assert not world.snapshot().part_inserted
    part, hole = await last_look(world)
    assert hole.seen, hole.reason
    v = pocket_verdict(sc, hole.t_base_body, part.t_base_body if part.seen else None)
    assert not v.confirmed, v


def mean_wrench(world: MujocoWorld, seconds: float = 0.2) -> np.ndarray:
    out = []
    for _ in range(round(seconds / world.timestep_s)):
        world.step_for(world.timestep_s)
        out.append(world.wrist_wrench())
    return np.mean(out, axis=0)


def test_a_slip_just_above_the_floor_leaves_the_part_standing_between_the_pads() -> None:
    """Why the slip near the hole is not caught yet (``test_executive_health_sim``'s xfail):
    the part drops the approach's few mm onto the floor and stands between the frictionless
    pads -- the fingers do not move, so the 2F has nothing to report -- and only its weight
    leaves the wrist."""
    world = MujocoWorld("card")
    drive.pick(world, world.scene.scenario.plan.delta0_mm / 1000)
    hole = world.scene.t_base_hole
    depth = world.scene.hole_dims_m[2]
    tcp = world.flange_pose() @ world.scene.t_flange_tcp
    tip = hole @ np.array([0.02, 0.0, depth + 0.005, 1.0])  # 5 mm above the rim
    over = tcp.copy()
    over[:3, 3] += tip[:3] - world.part_pose()[:3, 3]
    above = over.copy()
    above[2, 3] += 0.05
    drive.move_tcp(world, above, speed_m_s=0.1)
    drive.move_tcp(world, over, speed_m_s=0.05)
    before, opening = mean_wrench(world), world.finger_opening()
    world.slip_part()
    world.step_for(0.3)
    snap = world.snapshot()
    assert snap.part_grasped and "hole_floor-part" in snap.contacts
    assert world.finger_opening() == pytest.approx(opening, abs=2e-4)
    weight = world.scene.scenario.part.mass_kg * 9.81
    change = float(np.linalg.norm(mean_wrench(world)[:3] - before[:3]))
    assert 0.5 * weight < change < 2.0 * weight, (change, weight)  # 0.27 N for the 20 g card
