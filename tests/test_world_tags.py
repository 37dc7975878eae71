"""The MuJoCo world's tags, rendered by the webcam fake and served over HTTP, give the camera
driver the part's and the hole's true poses within the webcam issue's figures (1 mm, 0.5°)."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest
from test_camera_helpers import LENS, WAIT_S

from sdi_hw.config.camera import CameraConfig, TagLayout
from sdi_hw.drivers.camera.camera import Camera
from sdi_hw.drivers.camera.locate import TagLocator
from sdi_hw.fakes.webcam.fake import WebcamFake
from sdi_hw.fakes.webcam.render import RenderSettings
from sdi_hw.fakes.webcam.scene import aim_at_tag
from sdi_hw.fakes.world.mujoco_world import MujocoWorld
from sdi_hw.geometry import angle_between_rotations, invert, matrix_to_pose

#: The webcam issue's accuracy figures for a tag seen at 0.3-0.6 m.
MAX_MM = 1.0
MAX_DEG = 0.5
#: Long enough for the soft weld to settle the camera after the aim (s of simulated time).
#: Long enough for the tool to follow the jump of the command from home to the view pose: the
#: world's set-point moves no faster than the arm's top rate (``MOCAP_MAX_RATE_RAD_S``: half
#: a turn in 1 s), then settles.
SETTLE_S = 1.5


def _config(world: MujocoWorld, url: str) -> CameraConfig:
    lay, scene = world.scene.layout, world.scene
    return CameraConfig(
        source=url,
        intrinsics=LENS,
        cam_in_flange=tuple(matrix_to_pose(lay.cam_in_flange)),  # type: ignore[arg-type]
        part_tag=TagLayout(
            tag_id=lay.part_tag_id,
            size_m=lay.part_tag_size_m,
            body_in_tag=tuple(matrix_to_pose(invert(scene.t_part_tag))),  # type: ignore[arg-type]
        ),
        hole_tag=TagLayout(
            tag_id=lay.hole_tag_id,
            size_m=lay.hole_tag_size_m,
            body_in_tag=tuple(matrix_to_pose(invert(scene.t_hole_tag))),  # type: ignore[arg-type]
        ),
        stall_timeout_s=1.0,
        open_timeout_s=2.0,
    )


def _errors(t_est: np.ndarray, t_true: np.ndarray) -> tuple[float, float]:
    mm = 1000 * float(np.linalg.norm(t_est[:3, 3] - t_true[:3, 3]))
    deg = float(np.degrees(angle_between_rotations(t_est[:3, :3], t_true[:3, :3])))
    return mm, deg


@pytest.mark.parametrize(
    ("name", "distance_m", "azimuth_deg"),
    [("hole", 0.4, 30.0), ("part", 0.35, 180.0)],
)
async def test_driver_reads_true_pose_from_the_worlds_tags(
    name: str, distance_m: float, azimuth_deg: float
) -> None:
    world = MujocoWorld("card")
    # Aim (the part tag faces sideways: look from above it, azimuth 180°), let the tool settle.
    aim_at_tag(world, name, distance_m, tilt_deg=20, azimuth_deg=azimuth_deg, roll_deg=10)
    world.step_for(SETTLE_S)
    flange = world.flange_pose()  # what the arm reports: the commanded pose
    fake = WebcamFake(world, RenderSettings.from_intrinsics(LENS), fps=15.0).start()
    try:
        async with asyncio.timeout(WAIT_S), Camera(_config(world, fake.url)) as cam:
            async with TagLocator(cam, flange_pose_at=lambda _t: flange) as loc:
                res = await (loc.locate_hole() if name == "hole" else loc.locate_part())
    finally:
        fake.stop()
    assert res.seen, res.reason
    truth = world.hole_pose() if name == "hole" else world.part_pose()
    mm, deg = _errors(res.t_base_body, truth)
    assert mm < MAX_MM and deg < MAX_DEG, (mm, deg)
    # The tool really is where the weld put it: the camera moved with the physics, not by fiat.
    assert world.stats().steps == round(SETTLE_S / world.timestep_s)
