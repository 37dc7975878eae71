"""Rigid transforms: planar (SE(2)) and spatial (SE(3)), UR poses, and the hole's task plane.

Conventions: homogeneous 4×4 matrices map child-frame coordinates to parent-frame coordinates
(``T_base_tool @ p_tool = p_base``). A UR pose is ``[x, y, z, rx, ry, rz]`` in metres with an
axis-angle rotation vector in radians, exactly as the controller reports ``actual_TCP_pose``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

Array = NDArray[np.float64]


# --- planar -------------------------------------------------------------------------------


def rot2(angle: float) -> Array:
    """2×2 rotation by ``angle`` (rad, counter-clockwise)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def se2(x: float, y: float, angle: float) -> Array:
    """3×3 homogeneous planar transform."""
    t = np.eye(3)
    t[:2, :2] = rot2(angle)
    t[:2, 2] = (x, y)
    return t


def rotate_about(point: ArrayLike, pivot: ArrayLike, angle: float) -> Array:
    """Rotate planar point(s) ``point`` (…, 2) about ``pivot`` by ``angle`` (rad)."""
    p = np.asarray(point, float)
    c = np.asarray(pivot, float)
    return (p - c) @ rot2(angle).T + c


# --- spatial ------------------------------------------------------------------------------


def se3(rotation: ArrayLike | None = None, translation: ArrayLike | None = None) -> Array:
    """4×4 homogeneous transform from a 3×3 rotation and a translation."""
    t = np.eye(4)
    if rotation is not None:
        t[:3, :3] = np.asarray(rotation, float)
    if translation is not None:
        t[:3, 3] = np.asarray(translation, float)
    return t


def invert(t: ArrayLike) -> Array:
    """Inverse of a rigid 4×4 transform (without a general matrix inverse)."""
    t = np.asarray(t, float)
    out = np.eye(4)
    r = t[:3, :3]
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ t[:3, 3]
    return out


def axis_angle_rows(axis: Sequence[float], angle: float) -> list[list[float]]:
    """Rows of the rotation by ``angle`` (rad) about the unit ``axis``: Rodrigues' formula in
    scalars, for per-cycle code where numpy's per-call overhead would dominate."""
    x, y, z = axis
    c, s = math.cos(angle), math.sin(angle)
    v = 1.0 - c
    return [
        [c + x * x * v, x * y * v - z * s, x * z * v + y * s],
        [y * x * v + z * s, c + y * y * v, y * z * v - x * s],
        [z * x * v - y * s, z * y * v + x * s, c + z * z * v],
    ]


def rotvec_matrix(rx: float, ry: float, rz: float) -> Array:
    """3×3 rotation of the axis-angle vector (rad): the same matrix as scipy's
    ``Rotation.from_rotvec`` to 1e-15, at a tenth of its cost (the state stream converts a
    pose 500 times a second)."""
    th = math.sqrt(rx * rx + ry * ry + rz * rz)
    if th < 1e-12:  # second order: I + [r]x
        return np.array([[1.0, -rz, ry], [rz, 1.0, -rx], [-ry, rx, 1.0]])
    return np.array(axis_angle_rows((rx / th, ry / th, rz / th), th))


def pose_to_matrix(pose: Sequence[float] | ArrayLike) -> Array:
    """UR pose ``[x, y, z, rx, ry, rz]`` → 4×4 transform."""
    p = np.asarray(pose, float)
    if p.shape != (6,):
        raise ValueError(f"a UR pose has 6 numbers, got shape {p.shape}")
    return se3(rotvec_matrix(float(p[3]), float(p[4]), float(p[5])), p[:3])


def matrix_to_pose(t: ArrayLike) -> Array:
    """4×4 transform → UR pose ``[x, y, z, rx, ry, rz]`` (rotation vector of norm ≤ π)."""
    t = np.asarray(t, float)
    rv = Rotation.from_matrix(t[:3, :3]).as_rotvec()
    return np.concatenate([t[:3, 3], rv])


def pose_trans(p_from: ArrayLike, p_from_to: ArrayLike) -> Array:
    """URScript's ``pose_trans``: compose two UR poses."""
    return matrix_to_pose(pose_to_matrix(p_from) @ pose_to_matrix(p_from_to))


def pose_inv(p: ArrayLike) -> Array:
    """URScript's ``pose_inv``."""
    return matrix_to_pose(invert(pose_to_matrix(p)))


def rotation_about_axis(axis: ArrayLike, angle: float) -> Array:
    """3×3 rotation by ``angle`` (rad) about a unit ``axis``."""
    a = np.asarray(axis, float)
    return Rotation.from_rotvec(a / np.linalg.norm(a) * angle).as_matrix()


def angle_between_rotations(r1: ArrayLike, r2: ArrayLike) -> float:
    """Geodesic angle (rad) between two 3×3 rotations."""
    r = np.asarray(r1, float).T @ np.asarray(r2, float)
    return float(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)))


# --- cameras ---------------------------------------------------------------------------

#: Camera looking straight at a tag's face: x along the tag's x, y along −y, z into the face.
_FACING = np.diag([1.0, -1.0, -1.0])


def camera_facing(
    t_base_tag: ArrayLike,
    distance_m: float,
    *,
    tilt_deg: float = 0.0,
    azimuth_deg: float = 0.0,
    roll_deg: float = 0.0,
) -> Array:
    """A camera pose (optical frame in base) ``distance_m`` from a tag (or any frame with z out
    of a face), aimed at its centre.

    The camera orbits the tag: tilted by ``tilt_deg`` away from the tag's normal towards the
    direction ``azimuth_deg`` (about the tag's z), then rolled about its own axis.
    """
    orbit = Rotation.from_euler("ZX", [azimuth_deg, tilt_deg], degrees=True).as_matrix()
    roll = Rotation.from_euler("z", roll_deg, degrees=True).as_matrix()
    t_tag_cam = np.eye(4)
    t_tag_cam[:3, :3] = orbit @ _FACING @ roll
    t_tag_cam[:3, 3] = orbit @ np.array([0.0, 0.0, distance_m])
    return np.asarray(t_base_tag, float) @ t_tag_cam


# --- the hole's task plane ----------------------------------------------------------------


@dataclass(frozen=True)
class TaskFrame:
    """The plane of the paper's planar model, placed in the robot base frame.

    ``origin`` is the hole corner G; ``floor_dir`` points from G along the hole floor into the
    hole; ``wall_dir`` points from G along the corner wall, away from the floor (it is the
    floor's normal). Planar coordinates (x, y) map to ``origin + x·floor_dir + y·wall_dir``;
    planar angles are counter-clockwise about ``normal = floor_dir × wall_dir``.
    """

    origin: Array
    floor_dir: Array
    wall_dir: Array

    def __post_init__(self) -> None:
        f = np.asarray(self.floor_dir, float)
        w = np.asarray(self.wall_dir, float)
        if abs(np.linalg.norm(f) - 1) > 1e-6 or abs(np.linalg.norm(w) - 1) > 1e-6:
            raise ValueError("floor_dir and wall_dir must be unit vectors")
        if abs(f @ w) > 1e-6:
            raise ValueError("floor_dir and wall_dir must be perpendicular")

    @property
    def normal(self) -> Array:
        """Normal of the task plane (planar rotations are about it)."""
        return np.cross(self.floor_dir, self.wall_dir)

    @property
    def rotation(self) -> Array:
        """3×3 whose columns are floor_dir, wall_dir, normal (plane → base)."""
        return np.column_stack([self.floor_dir, self.wall_dir, self.normal])

    @property
    def matrix(self) -> Array:
        """4×4 transform of the task frame in the base frame."""
        return se3(self.rotation, self.origin)

    def to_base(self, xy: ArrayLike) -> Array:
        """Planar point(s) (…, 2) → base-frame point(s) (…, 3)."""
        p = np.asarray(xy, float)
        return (
            np.asarray(self.origin)
            + p[..., :1] * np.asarray(self.floor_dir)
            + p[..., 1:2] * np.asarray(self.wall_dir)
        )

    def to_plane(self, p_base: ArrayLike) -> Array:
        """Base-frame point(s) (…, 3) → planar (…, 2), dropping the out-of-plane part."""
        d = np.asarray(p_base, float) - np.asarray(self.origin)
        return np.stack([d @ self.floor_dir, d @ self.wall_dir], axis=-1)

    def planar_rotation(self, angle: float) -> Array:
        """3×3 base-frame rotation that turns the plane by ``angle`` (rad) about its normal."""
        return rotation_about_axis(self.normal, angle)

    def gravity_in_plane(self, g_base: ArrayLike = (0.0, 0.0, -1.0)) -> Array:
        """The in-plane components of a base-frame gravity direction."""
        g = np.asarray(g_base, float)
        return np.array([g @ self.floor_dir, g @ self.wall_dir])

    @classmethod
    def from_hole_pose(cls, t_base_hole: ArrayLike) -> TaskFrame:
        """From the hole frame: origin at G, x along the floor into the hole, z out of the hole."""
        t = np.asarray(t_base_hole, float)
        return cls(origin=t[:3, 3].copy(), floor_dir=t[:3, 0].copy(), wall_dir=t[:3, 2].copy())

    @classmethod
    def level(cls, corner: ArrayLike, floor_heading: float) -> TaskFrame:
        """A hole in a level surface: the floor runs at ``floor_heading`` (rad) about +z."""
        f = np.array([np.cos(floor_heading), np.sin(floor_heading), 0.0])
        return cls(origin=np.asarray(corner, float), floor_dir=f, wall_dir=np.array([0, 0, 1.0]))

    @classmethod
    def vertical(cls, corner: ArrayLike, out_of_wall: ArrayLike) -> TaskFrame:
        """A hole in a vertical wall whose face points along ``out_of_wall`` (horizontal).

        G is the hole's lower corner: the floor (the wall face) runs upwards from G, and the
        corner wall at G faces up, so gravity holds the part's tip in the corner.
        """
        n = np.asarray(out_of_wall, float)
        n = n / np.linalg.norm(n)
        if abs(n[2]) > 1e-6:
            raise ValueError("out_of_wall must be horizontal for a vertical wall")
        return cls(origin=np.asarray(corner, float), floor_dir=np.array([0, 0, 1.0]), wall_dir=n)


def hole_pose_matrix(frame: TaskFrame) -> Array:
    """The hole frame (x along the floor, z out of the hole, origin at G) of a task frame."""
    return se3(np.column_stack([frame.floor_dir, -frame.normal, frame.wall_dir]), frame.origin)
