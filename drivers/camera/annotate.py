"""Draw detections on a frame (outline, first corner, id, camera-frame axes) for a PNG."""

from __future__ import annotations

import cv2
import numpy as np

from sdi_hw.config.camera import Intrinsics
from sdi_hw.drivers.camera.tags import TagPose, TagSighting, camera_matrix

GREEN, RED, BLUE, YELLOW = (0, 200, 0), (0, 0, 255), (255, 0, 0), (0, 220, 255)


def annotate(
    image: np.ndarray,
    sightings: list[TagSighting],
    poses: dict[int, TagPose],
    sizes: dict[int, float],
    intr: Intrinsics,
) -> np.ndarray:
    """A copy of ``image`` (BGR) with each tag outlined, its id, and its x (red), y (green) and
    z (blue) axes drawn half a tag long."""
    out = image.copy() if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    k = camera_matrix(intr)
    dist = np.asarray(intr.dist, float)
    for s in sightings:
        pts = np.round(s.corners).astype(np.int32)
        cv2.polylines(out, [pts], True, GREEN, 2)
        cv2.circle(out, tuple(int(v) for v in pts[0]), 6, YELLOW, 2)  # top-left as printed
        c = tuple(int(v) for v in np.round(s.center))
        cv2.putText(out, str(s.tag_id), c, cv2.FONT_HERSHEY_SIMPLEX, 1.0, RED, 2)
        pose = poses.get(s.tag_id)
        if pose is not None:
            rvec, _ = cv2.Rodrigues(pose.t_cam_tag[:3, :3])
            length = sizes.get(s.tag_id, 0.03) / 2
            cv2.drawFrameAxes(out, k, dist, rvec, pose.t_cam_tag[:3, 3], length, 2)
    return out
