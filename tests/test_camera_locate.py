"""Locating the part and the hole through the webcam fake over HTTP, in the base frame, and
the results when the tag is missing, wrong, covered, or the frames are black or stop."""

from __future__ import annotations

import asyncio
import time

import msgspec
import numpy as np
import pytest
from test_camera_helpers import WAIT_S, camera_config, start_fake

from sdi_hw.drivers.camera.camera import Camera
from sdi_hw.drivers.camera.errors import CameraStalled
from sdi_hw.drivers.camera.locate import TagLocator
from sdi_hw.drivers.camera.pose_history import PoseHistory
from sdi_hw.geometry import angle_between_rotations


def _errors(t_est: np.ndarray, t_true: np.ndarray) -> tuple[float, float]:
    mm = 1000 * float(np.linalg.norm(t_est[:3, 3] - t_true[:3, 3]))
    deg = float(np.degrees(angle_between_rotations(t_est[:3, :3], t_true[:3, :3])))
    return mm, deg


def _truth(fake, name: str) -> np.ndarray:
    return {b.name: b.t_base_tag for b in fake.world.tagged_bodies()}[name]


@pytest.mark.parametrize("distance", [0.3, 0.6])
async def test_hole_in_base_frame_within_1mm_and_half_degree(distance) -> None:
    fake = start_fake("hole", distance, tilt_deg=25)
    world = fake.world
    # The arm stands still; a generous hold keeps a busy loop from starving the history.
    history = PoseHistory(hold_s=0.5)
    fed = asyncio.Event()

    async def arm_state_stream() -> None:
        """What the executive wires in the cell: the arm's stream feeding the history."""
        while True:
            history.add(time.monotonic(), world.flange_pose())
            fed.set()
            await asyncio.sleep(0.008)  # 125 Hz, a CB3's RTDE rate

    feeder = asyncio.create_task(arm_state_stream())
    try:
        async with asyncio.timeout(WAIT_S):
            await fed.wait()  # history first: every frame must be newer than its start
        async with Camera(camera_config(fake.url)) as cam:
            async with TagLocator(cam, flange_pose_at=history.at) as loc:
                res = await loc.locate_hole()
    finally:
        feeder.cancel()
        await asyncio.gather(feeder, return_exceptions=True)
        fake.stop()
    assert res.seen, res.reason
    assert res.frames == 10 and res.used >= 8
    mm, deg = _errors(res.t_base_tag, _truth(fake, "hole"))
    assert mm < 1.0 and deg < 0.5, (mm, deg)
    # The camera-frame pose agrees with the world's camera → tag transform.
    t_cam_tag = np.linalg.inv(world.camera_pose()) @ _truth(fake, "hole")
    assert _errors(res.t_cam_tag, t_cam_tag)[0] < 1.0


async def test_part_body_pose_from_its_tag_layout() -> None:
    """The part's frame (its lower tip) follows from the tag pose and ``body_in_tag``."""
    fake = start_fake("part", 0.35, tilt_deg=25)
    try:
        async with Camera(camera_config(fake.url)) as cam:
            flange = fake.world.flange_pose()
            async with TagLocator(cam, flange_pose_at=lambda _t: flange) as loc:
                res = await loc.locate_part()
        assert res.seen, res.reason
        mm, deg = _errors(res.t_base_body, fake.world.part_pose())
        assert mm < 1.0 and deg < 0.5, (mm, deg)
        d = res.to_dict()
        assert d["seen"] and len(d["base_body_pose"]) == 6 and d["reason"] == ""
    finally:
        fake.stop()


async def test_without_a_pose_source_only_the_camera_frame_pose_is_given() -> None:
    fake = start_fake("hole", 0.4)
    try:
        async with Camera(camera_config(fake.url)) as cam, TagLocator(cam) as loc:
            res = await loc.locate_hole(frames=4)
        assert res.seen and res.t_cam_tag is not None
        assert res.t_base_tag is None and res.t_base_body is None
    finally:
        fake.stop()


async def test_missing_tag_is_a_not_seen_result_after_n_frames() -> None:
    fake = start_fake("hole", 0.45)  # the part is far outside this view
    try:
        async with Camera(camera_config(fake.url)) as cam, TagLocator(cam) as loc:
            res = await loc.locate_part(frames=6)
        assert not res.seen and res.frames == 6 and res.sightings == 0
        assert res.reason.startswith("tag 1 not seen: in 0 of 6 frames")
        assert res.t_cam_tag is None and res.other_ids == (2,)
    finally:
        fake.stop()


async def test_wrong_tag_id_is_named_in_the_reason() -> None:
    fake = start_fake("hole", 0.45)
    fake.faults.wrong_id(2, 5)
    try:
        async with Camera(camera_config(fake.url)) as cam, TagLocator(cam) as loc:
            res = await loc.locate_hole(frames=5)
            assert not res.seen and res.other_ids == (5,)
            assert "saw other ids [5]" in res.reason
            fake.faults.wrong_id(2, None)
            await loc.detect_frames(2)  # frames still in flight may show the wrong id
            assert (await loc.locate_hole(frames=5)).seen
    finally:
        fake.stop()


async def test_black_frames_are_said_to_be_black() -> None:
    fake = start_fake("hole", 0.45)
    fake.faults.black(True)
    try:
        async with Camera(camera_config(fake.url)) as cam, TagLocator(cam) as loc:
            await loc.detect_frames(2)  # frames rendered before the fault may still arrive
            res = await loc.locate_hole(frames=5)
        assert not res.seen and "all 5 frames black" in res.reason
    finally:
        fake.stop()


async def test_occluded_tag_is_not_seen() -> None:
    fake = start_fake("hole", 0.45)
    fake.faults.occlude(2)
    try:
        async with Camera(camera_config(fake.url)) as cam, TagLocator(cam) as loc:
            await loc.detect_frames(2)
            res = await loc.locate_hole(frames=5)
        assert not res.seen and "not seen" in res.reason and "black" not in res.reason
    finally:
        fake.stop()


async def test_stalled_camera_during_locate_raises_camera_stalled() -> None:
    fake = start_fake("hole", 0.45)
    try:
        cfg = camera_config(fake.url, stall_timeout_s=0.3, open_timeout_s=0.5)
        async with Camera(cfg) as cam, TagLocator(cam) as loc:
            await loc.detect_frames(1)
            fake.faults.stall(True)
            with pytest.raises(CameraStalled):
                await loc.locate_hole(frames=5)
    finally:
        fake.stop()


async def test_known_face_normal_fixes_a_head_on_tilt() -> None:
    """Head-on at 0.6 m a 30 mm tag's tilt is poorly fixed; the table's normal fixes it."""
    fake = start_fake("hole", 0.6, tilt_deg=0)
    try:
        base = camera_config(fake.url)
        layout = msgspec.structs.replace(base.hole_tag, face_normal_in_base=(0.0, 0.0, 1.0))
        cfg = msgspec.structs.replace(base, hole_tag=layout)
        flange = fake.world.flange_pose()
        async with Camera(cfg) as cam, TagLocator(cam, flange_pose_at=lambda _t: flange) as loc:
            res = await loc.locate_hole()
        assert res.seen, res.reason
        mm, deg = _errors(res.t_base_tag, _truth(fake, "hole"))
        assert mm < 1.0 and deg < 0.1, (mm, deg)
        assert res.normal_correction_deg < 5.0  # a small correction, not a wrong plane
    finally:
        fake.stop()
