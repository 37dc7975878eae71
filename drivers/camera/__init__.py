"""Wrist webcam: capture thread (OpenCV) → AprilTag poses → base-frame poses of part and hole."""

from sdi_hw.drivers.camera.camera import Camera
from sdi_hw.drivers.camera.capture import Frame, FrameGrabber
from sdi_hw.drivers.camera.errors import (
    BadImage,
    CameraError,
    CameraOpenError,
    CameraSourceError,
    CameraStalled,
    PoseUnavailable,
)
from sdi_hw.drivers.camera.locate import FrameTags, Located, TagLocator
from sdi_hw.drivers.camera.pose_history import PoseHistory
from sdi_hw.drivers.camera.tags import TagDetector, TagPose, TagSighting, estimate_tag_pose

__all__ = [
    "BadImage",
    "Camera",
    "CameraError",
    "CameraOpenError",
    "CameraSourceError",
    "CameraStalled",
    "Frame",
    "FrameGrabber",
    "FrameTags",
    "Located",
    "PoseHistory",
    "PoseUnavailable",
    "TagDetector",
    "TagLocator",
    "TagPose",
    "TagSighting",
    "estimate_tag_pose",
]
