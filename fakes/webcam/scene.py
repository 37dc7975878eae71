"""Put the wrist camera where it sees a tag: pure helpers for tests, benchmarks and the CLI."""

from __future__ import annotations

import numpy as np

from sdi_hw.fakes.world.base import Array, CellWorld
from sdi_hw.geometry import camera_facing

__all__ = ["aim_at_tag", "camera_facing", "flange_for_camera"]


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
