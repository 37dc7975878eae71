"""Put the wrist camera where it sees a tag: pure helpers for tests, benchmarks and the CLI."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from sdi_hw.fakes.world.base import Array, CellWorld

#: Camera looking straight at a tag's face: x along the tag's x, y along −y, z into the face.
_FACING = np.diag([1.0, -1.0, -1.0])


def camera_facing(
    t_base_tag: Array,
    distance_m: float,
    *,
    tilt_deg: float = 0.0,
    azimuth_deg: float = 0.0,
    roll_deg: float = 0.0,
) -> Array:
    """A camera pose (optical frame in base) ``distance_m`` from the tag, aimed at its centre.

    The camera orbits the tag: tilted by ``tilt_deg`` away from the tag's normal towards the
    direction ``azimuth_deg`` (about the tag's z), then rolled about its own axis.
    """
    orbit = Rotation.from_euler("ZX", [azimuth_deg, tilt_deg], degrees=True).as_matrix()
    roll = Rotation.from_euler("z", roll_deg, degrees=True).as_matrix()
    t_tag_cam = np.eye(4)
    t_tag_cam[:3, :3] = orbit @ _FACING @ roll
    t_tag_cam[:3, 3] = orbit @ np.array([0.0, 0.0, distance_m])
    return np.asarray(t_base_tag, float) @ t_tag_cam


def flange_for_camera(t_base_cam: Array, t_flange_cam: Array) -> Array:
    """The flange pose that puts the camera at ``t_base_cam``."""
    return np.asarray(t_base_cam, float) @ np.linalg.inv(np.asarray(t_flange_cam, float))


def aim_at_tag(
    world: CellWorld,
    tag_name: str,
    distance_m: float,
    *,
    tilt_deg: float = 0.0,
    azimuth_deg: float = 0.0,
    roll_deg: float = 0.0,
) -> Array:
    """Move the world's flange so its camera looks at the named tag; return the camera pose."""
    bodies = {b.name: b for b in world.tagged_bodies()}
    if tag_name not in bodies:
        raise KeyError(f"no tagged body {tag_name!r}; the world has {sorted(bodies)}")
    t_flange_cam = np.linalg.inv(world.flange_pose()) @ world.camera_pose()
    cam = camera_facing(
        bodies[tag_name].t_base_tag,
        distance_m,
        tilt_deg=tilt_deg,
        azimuth_deg=azimuth_deg,
        roll_deg=roll_deg,
    )
    world.set_flange_pose(flange_for_camera(cam, t_flange_cam))
    return world.camera_pose()
