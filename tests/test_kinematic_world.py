"""The stand-alone kinematic world every fake can run on."""

from __future__ import annotations

import itertools
import threading

import numpy as np
import pytest

from sdi_hw.fakes.world import CellWorld, KinematicWorld, KinematicWorldParams

G = 9.81


def _tool_down(x: float, y: float, z: float) -> np.ndarray:
    t = np.diag([1.0, -1.0, -1.0, 1.0])
    t[:3, 3] = (x, y, z)
    return t


def test_implements_the_world_interface() -> None:
    assert isinstance(KinematicWorld(), CellWorld)


def test_tool_hanging_down_reads_its_weight_along_the_tool_axis() -> None:
    w = KinematicWorld()
    w.set_flange_pose(_tool_down(0.3, 0.0, 0.5))
    f = w.wrist_wrench()
    assert f[:3] == pytest.approx([0.0, 0.0, w.p.tool_mass_kg * G])
    assert np.allclose(f[3:], 0.0)


def test_tool_held_sideways_reads_weight_and_moment() -> None:
    w = KinematicWorld()
    t = np.eye(4)
    t[:3, :3] = [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]  # tool axis along base +x
    t[:3, 3] = (0.3, 0.0, 0.5)
    w.set_flange_pose(t)
    f = w.wrist_wrench()
    m = w.p.tool_mass_kg * G
    assert np.linalg.norm(f[:3]) == pytest.approx(m)
    assert np.linalg.norm(f[3:]) == pytest.approx(m * w.p.tool_com_in_flange[2])


def _over_part(w: KinematicWorld, above_top_m: float) -> np.ndarray:
    p = w.p
    tip_z = p.part_home[2] + p.part_length_m + above_top_m
    return _tool_down(p.part_home[0], p.part_home[1], tip_z + p.fingertip_in_flange[2])


def test_pressing_on_the_part_top_edge_raises_the_force_with_the_push() -> None:
    w = KinematicWorld()
    readings = []
    for push in (0.0, 0.0005, 0.001, 0.002):
        w.set_flange_pose(_over_part(w, -push))
        readings.append(w.wrist_wrench()[2])
    assert readings[0] == pytest.approx(w.p.tool_mass_kg * G)
    assert all(b < a for a, b in itertools.pairwise(readings))
    assert "fingertips-part_top" in w.snapshot().contacts


def test_grasp_moves_the_part_with_the_flange_and_blocks_the_fingers() -> None:
    w = KinematicWorld(KinematicWorldParams())
    p = w.p
    pose = _over_part(w, -0.03)  # fingertips 30 mm below the top edge, around the part
    w.set_flange_pose(pose)
    w.set_finger_target(0.0)
    assert w.finger_opening() == pytest.approx(p.part_thickness_m)
    assert w.snapshot().part_grasped
    lifted = pose.copy()
    lifted[2, 3] += 0.1
    w.set_flange_pose(lifted)
    assert w.part_pose()[2, 3] == pytest.approx(p.part_home[2] + 0.1)
    assert w.wrist_wrench()[2] == pytest.approx((p.tool_mass_kg + p.part_mass_kg) * G)
    w.slip_part()
    assert not w.snapshot().part_grasped and w.snapshot().part_dropped


def test_fingers_close_freely_without_a_part() -> None:
    w = KinematicWorld()
    w.set_flange_pose(_tool_down(0.0, 0.6, 0.5))
    w.set_finger_target(0.01)
    assert w.finger_opening() == pytest.approx(0.01)
    assert not w.snapshot().part_grasped


def test_tags_and_camera() -> None:
    w = KinematicWorld()
    tags = {t.name: t for t in w.tagged_bodies()}
    assert {t.tag_id for t in tags.values()} == {w.p.part_tag_id, w.p.hole_tag_id}
    cam = w.camera_pose()
    assert np.allclose(cam, w.flange_pose() @ w.p.cam_in_flange)


def test_thread_safe_under_concurrent_writers_and_readers() -> None:
    w = KinematicWorld()
    stop = threading.Event()
    errors: list[BaseException] = []

    def writer() -> None:
        z = 0.4
        while not stop.is_set():
            z = 0.4 if z > 0.6 else z + 0.001
            w.set_flange_pose(_tool_down(0.2, 0.1, z))

    def reader() -> None:
        try:
            for _ in range(2000):
                f = w.wrist_wrench()
                assert np.isfinite(f).all()
                w.snapshot()
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    t1 = threading.Thread(target=writer)
    t2 = threading.Thread(target=reader)
    t1.start()
    t2.start()
    t2.join(timeout=30)
    stop.set()
    t1.join(timeout=30)
    assert not errors
