"""Driving a :class:`MujocoWorld` directly (manual mode), as the UR and 2F fakes would.

For the world's own fidelity tests and benchmark: smooth flange moves, finger moves, guarded
moves on the wrist wrench, the paper's pick from the holder and contact at the corner G, and
following a planned path of the planar model (``sdi_hw.planner`` waypoints, or the same
kinematics generated here). Nothing here reads the part's true pose to steer: like the real
procedure it finds the part's top edge and the hole's corner by force.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from sdi_hw.fakes.world.base import Array
from sdi_hw.fakes.world.errors import DriveError
from sdi_hw.fakes.world.mujoco_world import MujocoWorld
from sdi_hw.geometry import TaskFrame, invert, rot2, se3

#: Default flange speeds for moves between keyframes (m/s, rad/s): the scenario's speeds.
TRAVEL_M_S = 0.15
GUARD_M_S = 0.005
#: Guarded moves give up after this distance (m) with no contact: a missed part or hole.
GUARD_MAX_TRAVEL_M = 0.05
#: Fingers are considered settled when the opening changes less than this per step (m).
SETTLED_M = 2e-6
FINGER_SETTLE_MAX_S = 1.5
#: Extra squeeze below the geometric opening while a part is held (m): position-controlled
#: fingers need a small interference to press; 1 mm x kp = 100 N, inside the 235 N limit.
SQUEEZE_M = 0.001


def tool_down(x: float, y: float, z: float) -> Array:
    return se3(np.diag([1.0, -1.0, -1.0]), (x, y, z))


def move_tcp(
    world: MujocoWorld,
    t_base_tcp: Array,
    *,
    speed_m_s: float = TRAVEL_M_S,
    speed_rad_s: float = np.radians(20),
) -> None:
    """Move the TCP in a straight line (position) and a slerp (rotation) to ``t_base_tcp``."""
    t_flange_tcp = world.scene.t_flange_tcp
    start = world.flange_pose() @ t_flange_tcp
    dist = float(np.linalg.norm(t_base_tcp[:3, 3] - start[:3, 3]))
    rots = Rotation.from_matrix(np.stack([start[:3, :3], t_base_tcp[:3, :3]]))
    ang = float((rots[0].inv() * rots[1]).magnitude())
    n = max(1, int(np.ceil(max(dist / speed_m_s, ang / speed_rad_s) / world.timestep_s)))
    slerp = Slerp([0.0, 1.0], rots)
    inv_ft = invert(t_flange_tcp)
    for i in range(1, n + 1):
        s = i / n
        s = 0.5 - 0.5 * np.cos(np.pi * s)  # smooth start and stop
        t = se3(slerp([s]).as_matrix()[0], (1 - s) * start[:3, 3] + s * t_base_tcp[:3, 3])
        world.set_flange_pose(t @ inv_ft)
        world.step_for(world.timestep_s)


def set_opening(world: MujocoWorld, opening_m: float, *, settle: bool = True) -> float:
    """Command the fingers and (optionally) step until they stop; returns the opening reached."""
    world.set_finger_target(opening_m)
    if not settle:
        return world.finger_opening()
    prev = world.finger_opening()
    for _ in range(int(FINGER_SETTLE_MAX_S / world.timestep_s)):
        world.step_for(world.timestep_s)
        now = world.finger_opening()
        if abs(now - prev) < SETTLED_M and abs(now - opening_m) < 0.05:
            # settled (at the target, or stopped by the part)
            if abs(now - opening_m) < 1e-4 or world.snapshot().part_grasped:
                break
        prev = now
    return world.finger_opening()


def guarded_move(
    world: MujocoWorld,
    direction_base: Sequence[float] | Array,
    force_n: float,
    *,
    speed_m_s: float = GUARD_M_S,
    max_travel_m: float = GUARD_MAX_TRAVEL_M,
) -> float:
    """Move the flange along ``direction_base`` until the wrist force opposing it exceeds
    ``force_n`` (relative to the reading at the start); returns the distance travelled."""
    d = np.asarray(direction_base, float)
    d = d / np.linalg.norm(d)
    start = world.flange_pose()
    rot = start[:3, :3]
    bias = rot @ world.wrist_wrench()[:3]
    step = speed_m_s * world.timestep_s
    travelled = 0.0
    while travelled < max_travel_m:
        travelled += step
        t = start.copy()
        t[:3, 3] += d * travelled
        world.set_flange_pose(t)
        world.step_for(world.timestep_s)
        f_base = world.tool_pose()[:3, :3] @ world.wrist_wrench()[:3] - bias
        # The tool loads the sensor along -d when something resists the motion along d
        # (the wrench is the external load on the tool: reaction forces point against d).
        if -(f_base @ d) > force_n:
            return travelled
    raise DriveError(f"no contact within {max_travel_m * 1000:.0f} mm along {d.round(3)}")


def pick(world: MujocoWorld, delta_m: float, *, touch_n: float = 3.0) -> None:
    """The paper's pick: above the part, find its top edge by force, back off, grasp at δ0.

    The part's x, y come from its holder's pose (what the camera gives the procedure); its
    height is found by touching the top edge with the closed fingertips.
    """
    home = world.scene.t_base_part_home
    length = world.scene.part_dims_m[2]
    above = tool_down(home[0, 3], home[1, 3], home[2, 3] + length + 0.03)
    set_opening(world, 0.0)  # closed: the fingertips together touch the edge
    move_tcp(world, above)
    guarded_move(world, (0, 0, -1), touch_n)
    tip_z = (world.flange_pose() @ world.scene.t_flange_tcp)[2, 3]
    move_tcp(world, tool_down(home[0, 3], home[1, 3], tip_z + 0.01), speed_m_s=0.02)
    set_opening(world, world.scene.part_dims_m[0] + 0.02)
    move_tcp(world, tool_down(home[0, 3], home[1, 3], tip_z - delta_m), speed_m_s=0.02)
    set_opening(world, 0.0)
    if not world.snapshot().part_grasped:
        raise DriveError("the fingers closed without holding the part")


@dataclass(frozen=True)
class PlanarPose:
    """One configuration of the planar model: θ, ψ (rad), δ (m) and the opening to command."""

    primitive: str
    theta: float
    psi: float
    delta: float

    def contact_a(self, length: float, thick: float) -> Array:
        u = np.array([np.cos(self.theta), np.sin(self.theta)])
        n = np.array([-np.sin(self.theta), np.cos(self.theta)])
        return (length - self.delta) * u + thick * n

    def finger_dir(self) -> Array:
        u = np.array([np.cos(self.theta), np.sin(self.theta)])
        return rot2(self.psi) @ (-u)

    def opening(self, thick: float) -> float:
        return self.delta * np.sin(self.psi) + thick * np.cos(self.psi)

    def tcp_xy(self, length: float, thick: float) -> Array:
        f = self.finger_dir()
        m = rot2(np.pi / 2) @ f
        return self.contact_a(length, thick) + self.opening(thick) / 2 * m


def planar_tcp_pose(frame: TaskFrame, xy: Sequence[float] | Array, phi: float) -> Array:
    """The TCP pose in base for a planar TCP point and finger direction angle φ (rad):
    tool z along the fingers, x from finger #1 to finger #2 (φ + 90°), y the plane normal."""
    f = np.array([np.cos(phi), np.sin(phi)])
    m = rot2(np.pi / 2) @ f
    z = f[0] * frame.floor_dir + f[1] * frame.wall_dir
    x = m[0] * frame.floor_dir + m[1] * frame.wall_dir
    return se3(np.column_stack([x, np.cross(z, x), z]), frame.to_base(xy))


def paper_path(
    theta0: float, delta0: float, eps1: float, eps2: float, step: float = np.radians(1.0)
) -> list[PlanarPose]:
    """tilt 90°→θ0, regrasp ψ 0→90°−ε1, tilt θ0→ε2 (radians, metres): the planner's path
    up to the tuck, by the same kinematics (used when ``sdi_hw.planner`` is absent)."""

    def span(a: float, b: float) -> np.ndarray:
        n = max(1, int(np.ceil(abs(b - a) / step)))
        return np.linspace(a, b, n + 1)[1:]

    out = [PlanarPose("tilt", np.pi / 2, 0.0, delta0)]
    out += [PlanarPose("tilt", th, 0.0, delta0) for th in span(np.pi / 2, theta0)]
    psi1 = np.pi / 2 - eps1
    out += [PlanarPose("regrasp", theta0, ps, delta0) for ps in span(0.0, psi1)]
    out += [PlanarPose("tilt2", th, psi1, delta0) for th in span(theta0, eps2)]
    return out


def follow(
    world: MujocoWorld,
    frame: TaskFrame,
    poses: Iterable[tuple[Array, float]],
    *,
    speed_rad_s: float = np.radians(10),
) -> None:
    """Drive the TCP through (planar xy, φ) keyframes with openings: ((x, y, φ), opening)."""
    for (x, y, phi), opening in poses:
        world.set_finger_target(max(0.0, opening))
        move_tcp(world, planar_tcp_pose(frame, (x, y), phi), speed_rad_s=speed_rad_s)


def tuck_keyframes(
    frame_xy_tip2: Array, phi_start: float, phi_end: float, tcp_start: Array, opening: float
) -> list[tuple[Array, float]]:
    """Rotate the gripper about finger #2's tip from φ_start to φ_end (1° steps)."""
    out: list[tuple[Array, float]] = []
    n = max(1, int(np.ceil(abs(phi_end - phi_start) / np.radians(1.0))))
    for k in range(1, n + 1):
        a = (phi_end - phi_start) * k / n
        xy = rot2(a) @ (tcp_start - frame_xy_tip2) + frame_xy_tip2
        out.append((np.array([xy[0], xy[1], phi_start + a]), opening))
    return out


@dataclass(frozen=True)
class InsertionResult:
    """What a driven insertion ended with (ground truth) and the frame it found G in."""

    inserted: bool
    dropped: bool
    frame: TaskFrame
    max_force_n: float


def contact_corner(world: MujocoWorld, delta: float, *, force_n: float = 3.0) -> TaskFrame:
    """Carry the held part over the hole, touch the floor, slide to the corner wall (by force).

    Returns the hole-corner frame found by force: its origin is the corner G itself (the
    part's upper face was against the corner wall, its lower-face tip one thickness from it).
    """
    hole = world.scene.task_frame  # the hole's pose as the camera would give it
    t, _, length = world.scene.part_dims_m
    start = PlanarPose("tilt", np.pi / 2, 0.0, delta)
    tcp_model = start.tcp_xy(length, t)
    # Above the floor, 15 mm into the hole from the corner wall, 15 mm up.
    guess = TaskFrame(hole.origin + hole.floor_dir * (t + 0.015), hole.floor_dir, hole.wall_dir)
    phi = float(np.arctan2(*start.finger_dir()[::-1]))
    lifted = world.flange_pose() @ world.scene.t_flange_tcp
    lifted[:3, 3] += np.array([0, 0, 0.1])
    move_tcp(world, lifted)
    move_tcp(world, planar_tcp_pose(guess, tcp_model + np.array([0.0, 0.015]), phi))
    guarded_move(world, -hole.wall_dir, force_n)
    guarded_move(world, -hole.floor_dir, force_n)
    tcp = world.flange_pose() @ world.scene.t_flange_tcp
    x_corner = tcp_model[0] + corner_shift(t, np.pi / 2)
    origin = tcp[:3, 3] - (x_corner * hole.floor_dir + tcp_model[1] * hole.wall_dir)
    return TaskFrame(origin, hole.floor_dir, hole.wall_dir)


def corner_shift(thick: float, theta: float) -> float:
    """Where the planar model's G (the tip of the part's lower face) sits, along the floor from
    the corner wall (m), so that the part's end stays against the wall at θ.

    A part of thickness t tilted to θ has its upper-face corner at G + t·n, which touches the
    wall when G is t·sin θ from it (t at θ = 90°, 0 when the part lies flat). Without it a
    frictionless floor lets the part slide towards the wall during regrasp. The planner's
    waypoints already include it (they are in the hole-corner frame).
    """
    return thick * np.sin(theta)


def drive_planar(
    world: MujocoWorld,
    frame: TaskFrame,
    poses: Sequence[PlanarPose],
    *,
    squeeze_m: float = SQUEEZE_M,
    speed_rad_s: float = np.radians(10),
) -> float:
    """Follow planar-model configurations; returns the largest wrist force seen (N)."""
    t, _, length = world.scene.part_dims_m
    peak = 0.0
    for p in poses:
        xy = p.tcp_xy(length, t) + np.array([corner_shift(t, p.theta), 0.0])
        f = p.finger_dir()
        world.set_finger_target(max(0.0, p.opening(t) - squeeze_m))
        pose = planar_tcp_pose(frame, xy, float(np.arctan2(f[1], f[0])))
        move_tcp(world, pose, speed_rad_s=speed_rad_s)
        peak = max(peak, float(np.linalg.norm(world.wrist_wrench()[:3])))
    return peak


def tuck_and_release(
    world: MujocoWorld, frame: TaskFrame, last: PlanarPose, *, squeeze_m: float = SQUEEZE_M
) -> None:
    """Rotate the gripper about finger #2's tip until the fingers point at the floor (θ → 0,
    ψ → 90°), then open and back the hand out along the fingers."""
    t, _, length = world.scene.part_dims_m
    f = last.finger_dir()
    m = rot2(np.pi / 2) @ f
    a = last.contact_a(length, t)
    d = last.opening(t)
    tip2 = a + d * m
    tcp = a + d / 2 * m
    shift = np.array([corner_shift(t, last.theta), 0.0])
    tip2, tcp = tip2 + shift, tcp + shift
    phi0 = float(np.arctan2(f[1], f[0])) % (2 * np.pi)
    phi1 = 1.5 * np.pi
    opening = max(0.0, d - squeeze_m)
    follow(world, frame, tuck_keyframes(tip2, phi0, phi1, tcp, opening))
    release(world, d)


def release(world: MujocoWorld, opening_m: float) -> None:
    """Open the hand past the part and back it out along the fingers."""
    set_opening(world, opening_m + 0.015)
    out = world.flange_pose() @ world.scene.t_flange_tcp
    out[:3, 3] -= out[:3, 2] * 0.04
    move_tcp(world, out, speed_m_s=0.03)
    world.step_for(0.3)


def drive_waypoints(
    world: MujocoWorld,
    frame: TaskFrame,
    waypoints: Iterable[Any],
    *,
    squeeze_m: float = SQUEEZE_M,
    speed_rad_s: float = np.radians(10),
) -> float:
    """Follow planner waypoints (duck-typed ``sdi_hw.planner.Waypoint``: ``tcp_xy_mm``,
    ``tool_angle_deg``, ``opening_mm``, ``theta_deg``); returns the largest wrist force (N)."""
    peak = 0.0
    for w in waypoints:
        xy = np.asarray(w.tcp_xy_mm, float) / 1000  # hole-corner frame, as planned
        world.set_finger_target(max(0.0, w.opening_mm / 1000 - squeeze_m))
        pose = planar_tcp_pose(frame, xy, np.radians(w.tool_angle_deg))
        move_tcp(world, pose, speed_rad_s=speed_rad_s)
        peak = max(peak, float(np.linalg.norm(world.wrist_wrench()[:3])))
    return peak


def run_insertion(world: MujocoWorld, poses: Sequence[PlanarPose]) -> InsertionResult:
    """The whole procedure on the world: pick at δ0, contact G, the path, tuck, release."""
    before_tuck = [p for p in poses if p.primitive != "tuck"]
    delta = before_tuck[0].delta
    pick(world, delta)
    frame = contact_corner(world, delta)
    peak = drive_planar(world, frame, before_tuck)
    tuck_and_release(world, frame, before_tuck[-1])
    snap = world.snapshot()
    return InsertionResult(snap.part_inserted, snap.part_dropped, frame, peak)


def poses_from_plan(plan: Any) -> list[PlanarPose]:
    """Planar poses from an ``sdi_hw.planner`` plan (duck-typed: fakes do not import it).

    Up to the tuck, δ stays δ0 (tilt and regrasp keep contact A where it is on the part); the
    tuck itself is driven by :func:`tuck_and_release` from the last pose before it.
    """
    delta = float(plan.delta0_mm) / 1000
    return [
        PlanarPose(w.primitive, np.radians(w.theta_deg), np.radians(w.psi_deg), delta)
        for w in plan.path
        if w.primitive != "tuck"
    ]
