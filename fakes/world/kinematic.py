"""A kinematic stand-in for the cell's physics, so each fake can run alone.

No dynamics: the gripper is wherever the flange is; a grasped part moves rigidly with it; the
wrist wrench is the tool's (and a grasped part's) weight plus penalty springs where the
fingertips or the part's lower tip press into the part's top edge, the surface, the hole floor
or the corner wall. Good enough for drivers' tests and guarded moves; the physics world of the
simulated cell replaces it for insertion itself.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import numpy as np

from sdi_hw.config.camera import CharucoBoardSpec
from sdi_hw.fakes.world.base import Array, PrintedBoard, TaggedBody, WorldSnapshot
from sdi_hw.fakes.world.scene import CellLayout, board_pose

G = 9.81


def _pose(x: float, y: float, z: float) -> Array:
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def _tool_down_at(x: float, y: float, z: float) -> Array:
    """A flange pose with the tool pointing straight down (flange z along base −z)."""
    t = np.diag([1.0, -1.0, -1.0, 1.0])
    t[:3, 3] = (x, y, z)
    return t


@dataclass
class KinematicWorldParams:
    """Geometry and masses of the simple world (metres, kg)."""

    tool_mass_kg: float = 1.2
    tool_com_in_flange: tuple[float, float, float] = (0.0, 0.0, 0.06)
    #: Fingertip centre in the flange frame (along the tool axis).
    fingertip_in_flange: tuple[float, float, float] = (0.0, 0.0, 0.212)
    max_opening_m: float = 0.085
    part_length_m: float = 0.085
    part_thickness_m: float = 0.005
    part_width_m: float = 0.040
    part_mass_kg: float = 0.02
    #: The part stands upright in its holder: its lower tip centre here (base frame).
    part_home: tuple[float, float, float] = (0.45, -0.25, 0.0)
    surface_z_m: float = 0.0
    #: Hole corner G (base frame) and the floor's heading about +z (rad).
    hole_corner: tuple[float, float, float] = (0.45, 0.15, -0.005)
    hole_heading_rad: float = 0.0
    hole_floor_m: float = 0.110
    hole_width_m: float = 0.044
    contact_stiffness_n_m: float = 20000.0
    part_tag_id: int = 1
    part_tag_size_m: float = 0.02
    hole_tag_id: int = 2
    hole_tag_size_m: float = 0.03
    #: Camera optical frame in the flange frame (4×4); default looks along the tool axis.
    cam_in_flange: Array = field(default_factory=lambda: _pose(0.0, -0.08, 0.05))
    #: The ChArUco board on the table: where the simulated cell's layout puts it.
    board: CharucoBoardSpec = field(default_factory=CharucoBoardSpec)
    t_base_board: Array = field(default_factory=lambda: board_pose(CellLayout()))


class KinematicWorld:
    """Thread-safe kinematic world implementing :class:`sdi_hw.fakes.world.base.CellWorld`."""

    def __init__(self, params: KinematicWorldParams | None = None) -> None:
        self.p = params or KinematicWorldParams()
        self._lock = threading.Lock()
        self._t0 = time.monotonic()
        p = self.p
        self._flange = _tool_down_at(p.part_home[0], p.part_home[1], 0.5)
        self._target_opening = p.max_opening_m
        self._opening = p.max_opening_m
        self._part = _pose(*p.part_home)  # part frame: origin lower tip centre, z along length
        self._part_in_flange: Array | None = None
        self._inserted = False
        self._dropped = False
        self._contacts: list[str] = []
        h = np.eye(4)
        c, s = np.cos(p.hole_heading_rad), np.sin(p.hole_heading_rad)
        h[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
        h[:3, 3] = p.hole_corner
        self._hole = h

    # --- CellWorld: inputs ----------------------------------------------------------------
    def set_flange_pose(self, t_base_flange: Array) -> None:
        with self._lock:
            self._flange = np.array(t_base_flange, float)
            if self._part_in_flange is not None:
                self._part = self._flange @ self._part_in_flange

    def flange_pose(self) -> Array:
        with self._lock:
            return self._flange.copy()

    def set_finger_target(self, opening_m: float) -> None:
        with self._lock:
            p = self.p
            target = float(np.clip(opening_m, 0.0, p.max_opening_m))
            self._target_opening = target
            between = self._part_between_fingers()
            if self._part_in_flange is None and between and target <= p.part_thickness_m:
                self._part_in_flange = np.linalg.inv(self._flange) @ self._part
                self._dropped = False
            if self._part_in_flange is not None and target > p.part_thickness_m + 0.001:
                self._release()
            blocked = self._part_in_flange is not None or between
            self._opening = max(target, p.part_thickness_m) if blocked else target

    def finger_opening(self) -> float:
        with self._lock:
            return self._opening

    def finger_setpoint(self) -> float:
        with self._lock:  # the fingers are where they are told at once (or blocked)
            return self._target_opening

    # --- CellWorld: outputs ---------------------------------------------------------------
    def wrist_wrench(self) -> Array:
        with self._lock:
            return self._wrench()

    def camera_pose(self) -> Array:
        with self._lock:
            return self._flange @ self.p.cam_in_flange

    def tagged_bodies(self) -> list[TaggedBody]:
        with self._lock:
            p = self.p
            # Part tag on its face, near its upper end; hole tag beside the hole on the surface.
            part_tag = self._part @ _pose(0.0, 0.0, p.part_length_m * 0.5)
            hole_tag = self._hole @ _pose(p.hole_floor_m / 2, -(p.hole_width_m / 2 + 0.03), 0.005)
            return [
                TaggedBody("part", p.part_tag_id, p.part_tag_size_m, part_tag),
                TaggedBody("hole", p.hole_tag_id, p.hole_tag_size_m, hole_tag),
            ]

    def boards(self) -> list[PrintedBoard]:
        return [PrintedBoard("board", self.p.board, self.p.t_base_board)]

    def snapshot(self) -> WorldSnapshot:
        with self._lock:
            return WorldSnapshot(
                time_s=time.monotonic() - self._t0,
                t_base_flange=self._flange.copy(),
                finger_opening_m=self._opening,
                wrench_sensor=self._wrench(),
                t_base_part=self._part.copy(),
                part_grasped=self._part_in_flange is not None,
                part_inserted=self._inserted,
                part_dropped=self._dropped,
                contacts=list(self._contacts),
            )

    # --- helpers for tests and fault hooks ------------------------------------------------
    def slip_part(self) -> None:
        """The part slips out of the fingers (a fault hook)."""
        with self._lock:
            if self._part_in_flange is not None:
                self._release()
                self._opening = self._target_opening

    def part_pose(self) -> Array:
        with self._lock:
            return self._part.copy()

    def hole_pose(self) -> Array:
        """The hole frame: origin at G, x along the floor, z out of the hole."""
        return self._hole.copy()

    # --- internals (called with the lock held) --------------------------------------------
    def _tip(self) -> Array:
        return (self._flange @ np.array([*self.p.fingertip_in_flange, 1.0]))[:3]

    def _part_between_fingers(self) -> bool:
        if self._part_in_flange is not None:
            return True
        tip = self._tip()
        local = np.linalg.inv(self._part) @ np.array([*tip, 1.0])
        p = self.p
        return (
            abs(local[0]) < p.part_thickness_m / 2 + 0.002
            and abs(local[1]) < p.part_width_m / 2
            and 0.0 < local[2] < p.part_length_m
        )

    def _release(self) -> None:
        self._part_in_flange = None
        lower = self._part[:3, 3]
        g = np.linalg.inv(self._hole) @ np.array([*lower, 1.0])
        axis_hole = self._hole[:3, :3].T @ self._part[:3, 2]
        inside = 0 <= g[0] <= self.p.hole_floor_m and abs(g[1]) < self.p.hole_width_m / 2
        near_floor = abs(g[2]) < 0.01
        flat = abs(axis_hole[2]) < np.sin(np.radians(5))
        self._inserted = bool(inside and near_floor and flat)
        self._dropped = not self._inserted

    def _wrench(self) -> Array:
        p = self.p
        r = self._flange[:3, :3]
        mass = p.tool_mass_kg + (p.part_mass_kg if self._part_in_flange is not None else 0.0)
        f_base = np.array([0.0, 0.0, -G * mass])
        com = np.array(p.tool_com_in_flange)
        torque = np.cross(com, r.T @ f_base)
        force = r.T @ f_base
        self._contacts = []
        k = p.contact_stiffness_n_m
        for name, point_base, push in self._contact_points():
            if push <= 0:
                continue
            self._contacts.append(name)
            f_c = k * push * np.array([0.0, 0.0, 1.0])  # reaction pushes the tool up
            local_pt = (np.linalg.inv(self._flange) @ np.array([*point_base, 1.0]))[:3]
            fc_s = r.T @ f_c
            force = force + fc_s
            torque = torque + np.cross(local_pt, fc_s)
        # The tool is in static equilibrium on the sensor: the load it puts on the sensor is the
        # sum of the external loads on the tool (gravity, contacts), moments about the sensor.
        return np.concatenate([force, torque])

    def _contact_points(self) -> list[tuple[str, Array, float]]:
        p = self.p
        out: list[tuple[str, Array, float]] = []
        tip = self._tip()
        if self._part_in_flange is None:
            top = (self._part @ np.array([0.0, 0.0, p.part_length_m, 1.0]))[:3]
            local = np.linalg.inv(self._part) @ np.array([*tip, 1.0])
            if abs(local[0]) < 0.01 and abs(local[1]) < p.part_width_m / 2:
                out.append(("fingertips-part_top", tip, top[2] - tip[2]))
            out.append(("fingertips-surface", tip, p.surface_z_m - tip[2]))
        else:
            lower = self._part[:3, 3]
            g = np.linalg.inv(self._hole) @ np.array([*lower, 1.0])
            in_hole = -0.002 <= g[0] <= p.hole_floor_m and abs(g[1]) < p.hole_width_m / 2
            floor_z = p.hole_corner[2] if in_hole else p.surface_z_m
            out.append(("part-floor" if in_hole else "part-surface", lower, floor_z - lower[2]))
        return out
