"""The dry cell's spring terminal and the container lid's extrusion in the MuJoCo world.

Both are driven like the executive does them (``executive/procedure.py``): grasp at δ0, the
pre-tilt in the air, contact G by force (down, then along the floor), the frame corrected at
the contact angle, regrasp at the executive's grip (the planned opening, no squeeze), the
second tilt, the dry cell's spring push, the tuck; the wrist force is watched against the
scenario's ``max_force_n`` as the executive does (the drive stops there and lets go).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sdi_hw.config import load_scenario
from sdi_hw.fakes.cell import SimCell
from sdi_hw.fakes.world import drive
from sdi_hw.fakes.world.mujoco_world import MujocoWorld
from sdi_hw.fakes.world.scene import SpringTerminal
from sdi_hw.geometry import TaskFrame
from sdi_hw.planner import plan as make_plan

GUARD_DOWN_N, GUARD_SIDE_N = 4.0, 3.0
APPROACH_OFFSET_M, CLEARANCE_M = 0.010, 0.010


def _shifted(frame: TaskFrame, dx: float, dy: float) -> TaskFrame:
    return TaskFrame(
        frame.origin + frame.floor_dir * dx + frame.wall_dir * dy, frame.floor_dir, frame.wall_dir
    )


def _pick(world: MujocoWorld, delta_m: float) -> None:
    """``drive.pick`` with the weld settled before the touch (a tall part's start pose is
    high; the touch's bias taken while the tool still swings tripped it in the air)."""
    home = world.scene.t_base_part_home
    length = world.scene.part_dims_m[2]
    drive.set_opening(world, 0.0)
    drive.move_tcp(world, drive.tool_down(home[0, 3], home[1, 3], home[2, 3] + length + 0.03))
    world.step_for(0.5)
    drive.guarded_move(world, (0, 0, -1), 3.0)
    tip_z = (world.flange_pose() @ world.scene.t_flange_tcp)[2, 3]
    xy = (home[0, 3], home[1, 3])
    drive.move_tcp(world, drive.tool_down(*xy, tip_z + 0.01), speed_m_s=0.02)
    drive.set_opening(world, world.scene.part_dims_m[0] + 0.02)
    drive.move_tcp(world, drive.tool_down(*xy, tip_z - delta_m), speed_m_s=0.02)
    drive.set_opening(world, 0.0)
    world.step_for(0.3)
    assert world.snapshot().part_grasped


def _theta_deg(world: MujocoWorld) -> float:
    frame = world.scene.task_frame
    u = world.part_pose()[:3, 2]
    return float(np.degrees(np.arctan2(u @ frame.wall_dir, u @ frame.floor_dir)))


def _insert(name: str, *, push: bool = True) -> tuple[MujocoWorld, float, float | None]:
    """One insertion the executive's way; returns the world, the peak wrist force and, when
    the force limit stopped it (where the executive faults), the part's θ there (deg)."""
    sc = load_scenario(name)
    p = make_plan(sc)
    world = MujocoWorld(sc)
    limit = sc.thresholds.max_force_n
    hole = world.scene.task_frame
    _pick(world, p.delta0_mm / 1000)
    theta_c = 90.0 - sc.variants.pre_tilt_deg
    tilt = sorted((w for w in p.path if w.primitive == "tilt"), key=lambda w: -w.theta_deg)
    off = (APPROACH_OFFSET_M, sc.hole.depth_mm / 1000 + CLEARANCE_M)
    above = _shifted(hole, *off)
    up = world.flange_pose() @ world.scene.t_flange_tcp
    up[2, 3] += 0.1
    drive.move_tcp(world, up)
    drive.drive_waypoints(world, above, tilt[:1])
    peak = drive.drive_waypoints(world, above, [w for w in tilt if w.theta_deg >= theta_c - 1e-9])
    drive.guarded_move(world, -hole.wall_dir, GUARD_DOWN_N, max_travel_m=off[1] + 0.01)
    drive.guarded_move(world, -hole.floor_dir, GUARD_SIDE_N, max_travel_m=off[0] + 0.01)
    # contact_g: the planned pose at the contact angle, put where the arm is.
    w_c = min(tilt, key=lambda w: abs(w.theta_deg - theta_c))
    tcp = (world.flange_pose() @ world.scene.t_flange_tcp)[:3, 3]
    d = tcp - hole.to_base(np.asarray(w_c.tcp_xy_mm) / 1000)
    frame = _shifted(hole, d @ hole.floor_dir, d @ hole.wall_dir)
    segments = [
        ("tilt", [w for w in tilt if w.theta_deg <= theta_c + 1e-9], drive.SQUEEZE_M),
        ("regrasp", [w for w in p.path if w.primitive == "regrasp"], 0.0),
        ("tilt2", [w for w in p.path if w.primitive == "tilt2"], 0.0),
        ("tuck", [w for w in p.path if w.primitive == "tuck"], drive.SQUEEZE_M),
    ]
    stopped: float | None = None
    for prim, ws, squeeze in segments:
        if prim == "regrasp":
            world.set_finger_force(20.0)  # CellOptions.regrasp_force_n
        for w in ws:
            f = drive.drive_waypoints(world, frame, [w], squeeze_m=squeeze)
            peak = max(peak, f)
            if f > limit:
                stopped = _theta_deg(world)
                break
        if stopped is not None:
            break
        if prim == "tilt2" and push and sc.variants.spring_push_mm > 0:
            step = sc.variants.spring_push_mm / 1000
            tcp_pose = world.flange_pose() @ world.scene.t_flange_tcp
            tcp_pose[:3, 3] -= hole.floor_dir * step
            drive.move_tcp(world, tcp_pose, speed_m_s=0.005)
            peak = max(peak, float(np.linalg.norm(world.wrist_wrench()[:3])))
            frame = _shifted(frame, -step, 0.0)
    drive.release(world, p.path[-1].opening_mm / 1000)
    world.step_for(0.5)
    return world, peak, stopped


def _spring_dof(world: MujocoWorld) -> tuple[int, int]:
    j = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_JOINT, "spring_plate")
    assert j >= 0
    return int(world.model.jnt_qposadr[j]), int(world.model.jnt_dofadr[j])


def test_spring_terminal_preload_rate_and_stop() -> None:
    world = MujocoWorld("drycell")
    sp = SpringTerminal()
    world.step_for(0.5)
    # At rest the stop holds the preload: the plate stays within 0.05 mm of it.
    comp = world.spring_compression()
    assert comp is not None and abs(comp) < 5e-5
    # Pushed in 3 mm the spring pushes back with preload + k * 3 mm.
    qadr, dadr = _spring_dof(world)
    world.data.qpos[qadr] = -0.003
    world.data.qvel[dadr] = 0.0
    mujoco.mj_forward(world.model, world.data)
    assert world.data.qfrc_passive[dadr] == pytest.approx(sp.preload_n + sp.stiffness_n_m * 0.003)
    # Other holes have no terminal.
    assert MujocoWorld("card").spring_compression() is None


def test_extrusion_is_a_lip_and_other_corners_are_walls() -> None:
    def corner_height(name: str) -> float:
        w = MujocoWorld(name)
        g = mujoco.mj_name2id(w.model, mujoco.mjtObj.mjOBJ_GEOM, "hole_wall_corner")
        return 2 * float(w.model.geom_size[g][2])

    assert corner_height("lid") == pytest.approx(load_scenario("lid").hole.lip_mm / 1000)
    assert corner_height("card") == pytest.approx(load_scenario("card").hole.depth_mm / 1000)


def test_hole_view_keeps_a_long_part_above_the_rim() -> None:
    for name in ("lid", "card"):
        cell = SimCell(name)
        scene = cell.world.scene
        flange = cell.view_poses()["hole"]
        tcp = flange @ scene.t_flange_tcp
        # The held part's lower tip, held at its very top edge (the worst case).
        tip = tcp[:3, 3] + tcp[:3, 2] * scene.part_dims_m[2]
        assert tip[2] > scene.t_base_part_home[2, 3] + 0.005, name
    # The short parts keep the view the tag reading was measured at.
    assert SimCell("card").hole_view_distance(30.0) < 0.4


@pytest.mark.slow
def test_drycell_seats_only_when_the_spring_is_pushed() -> None:
    limit = load_scenario("drycell").thresholds.max_force_n
    world, peak, stopped = _insert("drycell", push=True)
    snap = world.snapshot()
    assert stopped is None and peak < limit
    assert snap.part_inserted and not snap.part_dropped
    # It lies between the terminal and the far wall, the spring still pressing it.
    assert 0.0005 < world.spring_compression() < 0.004
    assert "part-spring_plate" in snap.contacts and "hole_wall_far-part" in snap.contacts

    _, peak, stopped = _insert("drycell", push=False)
    # Without the push the far end lands on the far wall's rim: the tuck presses past the
    # force limit (the executive faults there) with the cell still tilted on the rim.
    assert stopped is not None and peak > limit
    assert stopped > 5.0


@pytest.mark.slow
def test_lid_on_the_extrusion_with_the_pre_tilt() -> None:
    limit = load_scenario("lid").thresholds.max_force_n
    world, peak, stopped = _insert("lid")
    snap = world.snapshot()
    assert stopped is None and peak < limit
    assert snap.part_inserted and not snap.part_dropped
