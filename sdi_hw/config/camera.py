"""Webcam source, capture settings, intrinsics, hand-eye transform, tag detection and layouts."""

from __future__ import annotations

from typing import Annotated, Literal

import msgspec


class Intrinsics(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """Pinhole intrinsics (pixels) and OpenCV distortion (k1, k2, p1, p2, k3)."""

    width: Annotated[int, msgspec.Meta(ge=16, le=8192)] = 1920
    height: Annotated[int, msgspec.Meta(ge=16, le=8192)] = 1080
    fx: Annotated[float, msgspec.Meta(gt=0)] = 1400.0
    fy: Annotated[float, msgspec.Meta(gt=0)] = 1400.0
    cx: float = 960.0
    cy: float = 540.0
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)


class TagLayout(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """A tag on a body: its id, edge length, and the body frame in the tag frame."""

    tag_id: Annotated[int, msgspec.Meta(ge=0, le=586)]
    size_m: Annotated[float, msgspec.Meta(gt=0, le=1)]
    #: Pose of the body in the tag's frame [x, y, z, rx, ry, rz] (m, rad).
    body_in_tag: tuple[float, float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    #: When the tag's face direction is known in the base frame (a hole in a level table:
    #: [0, 0, 1]), the base-frame estimate is turned to face exactly that way; a small tag seen
    #: head-on fixes its own tilt poorly. Unset = use the estimate as measured.
    face_normal_in_base: tuple[float, float, float] | None = None


class CharucoBoardSpec(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """The printed ChArUco board ``sdi calibrate camera`` and ``hand-eye`` look at: squares
    across and down, the square's and the marker's edge (m, as printed: measure them), the
    ArUco dictionary (a ``cv2.aruco.DICT_*`` name). Where it lies is not needed."""

    squares_x: Annotated[int, msgspec.Meta(ge=3, le=40)] = 9
    squares_y: Annotated[int, msgspec.Meta(ge=3, le=40)] = 6
    square_m: Annotated[float, msgspec.Meta(gt=0, le=0.5)] = 0.03
    marker_m: Annotated[float, msgspec.Meta(gt=0, le=0.5)] = 0.022
    dictionary: Literal["DICT_4X4_50", "DICT_5X5_100", "DICT_6X6_250"] = "DICT_5X5_100"

    def __post_init__(self) -> None:
        if self.marker_m >= self.square_m:
            raise ValueError(
                f"camera.board: marker_m = {self.marker_m} must be smaller than square_m = "
                f"{self.square_m} (the marker sits inside a white square)"
            )

    @property
    def size_m(self) -> tuple[float, float]:
        """The board's chequered area, across and down (m)."""
        return self.squares_x * self.square_m, self.squares_y * self.square_m


class CameraConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """Where frames come from and how tags are turned into poses."""

    #: ``/dev/videoN``, a ``/dev/v4l/by-id/...`` path, a device index, or an http/https/rtsp URL.
    source: str = "/dev/video0"
    fps: Annotated[float, msgspec.Meta(gt=0, le=120)] = 15.0
    fourcc: str = "MJPG"
    #: V4L2 only: autofocus off and this focus value (device units) when set.
    autofocus: bool = False
    focus: float | None = None
    #: V4L2 only: manual exposure with this value (device units) when set, else auto exposure.
    exposure: float | None = None
    intrinsics: Intrinsics = Intrinsics()
    #: Camera pose in the flange frame [x, y, z, rx, ry, rz] (m, rad), from hand-eye calibration.
    cam_in_flange: tuple[float, float, float, float, float, float] = (
        0.0,
        -0.08,
        0.05,
        0.0,
        0.0,
        0.0,
    )
    family: Literal["tag36h11", "tag25h9", "tag16h5", "tagStandard41h12"] = "tag36h11"
    decimation: Annotated[float, msgspec.Meta(ge=1, le=8)] = 2.0
    threads: Annotated[int, msgspec.Meta(ge=1, le=16)] = 1
    #: pyapriltags quad_sigma: Gaussian blur before quad search (helps on noisy sensors).
    quad_sigma: Annotated[float, msgspec.Meta(ge=0, le=5)] = 0.8
    refine_edges: bool = True
    decode_sharpening: Annotated[float, msgspec.Meta(ge=0, le=5)] = 0.25
    #: Detections with more corrected bits than this are dropped (0 = exact codes only).
    max_hamming: Annotated[int, msgspec.Meta(ge=0, le=3)] = 0
    min_decision_margin: Annotated[float, msgspec.Meta(ge=0)] = 15.0
    average_frames: Annotated[int, msgspec.Meta(ge=1, le=100)] = 10
    #: A tag seen in fewer of the averaged frames than this is "not seen".
    min_sightings: Annotated[int, msgspec.Meta(ge=1, le=100)] = 3
    #: Sightings farther than these from the median pose are rejected as outliers.
    outlier_mm: Annotated[float, msgspec.Meta(gt=0)] = 3.0
    outlier_deg: Annotated[float, msgspec.Meta(gt=0)] = 2.0
    #: No new frame for this long is a stall: the capture is reopened.
    stall_timeout_s: Annotated[float, msgspec.Meta(gt=0, le=30)] = 2.0
    #: Opening a stream or device (FFmpeg probes the first frames of a URL) may take this long.
    open_timeout_s: Annotated[float, msgspec.Meta(gt=0, le=60)] = 5.0
    #: First wait before reopening after a failure; doubles up to reconnect_max_s.
    reconnect_min_s: Annotated[float, msgspec.Meta(gt=0, le=10)] = 0.2
    reconnect_max_s: Annotated[float, msgspec.Meta(gt=0, le=60)] = 5.0
    #: Subtracted from a frame's arrival time to estimate its exposure time (transport delay).
    latency_offset_s: Annotated[float, msgspec.Meta(ge=0, le=1)] = 0.0
    part_tag: TagLayout = TagLayout(tag_id=1, size_m=0.02)
    hole_tag: TagLayout = TagLayout(tag_id=2, size_m=0.03)
    #: The ChArUco board the camera and hand-eye calibrations look at.
    board: CharucoBoardSpec = CharucoBoardSpec()
