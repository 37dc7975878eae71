"""What commissioning adds to the cell file: the ids of the calibrations in force
(``[calibration]``, written by ``sdi calibrate``) and the taught poses (``[poses]``, written
by ``sdi teach``)."""

from __future__ import annotations

from collections.abc import Mapping

import msgspec

from sdi_hw.geometry import invert, matrix_to_pose, pose_to_matrix

Pose6 = tuple[float, float, float, float, float, float]


class CalibrationIds(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """The id of each calibration whose values the file holds (its dated JSON record's);
    unset: that part of the file is nominal. Every run record carries them."""

    ft: str | None = None
    camera: str | None = None
    hand_eye: str | None = None
    tcp: str | None = None
    gripper: str | None = None

    def in_force(self) -> dict[str, str]:
        """The ids that are set, by procedure."""
        return {k: v for k in self.__struct_fields__ if (v := getattr(self, k)) is not None}


class TaughtPose(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """A pose read off the arm (``sdi teach``): the TCP pose in the base frame as the
    controller reported it [x, y, z, rx, ry, rz] (m, rad), the joint positions (rad; None
    when the pose was computed, not read: the simulated cell's views), the TCP offset the
    controller had then, and when (UTC, ISO 8601)."""

    tcp_pose: Pose6
    joints: Pose6 | None = None
    tcp_offset: Pose6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    taught_utc: str = ""


#: The taught poses the executive's hand camera looks from, by the body it looks at.
VIEW_POSES = {"part": "view_part", "hole": "view_hole"}


def flange_views(poses: Mapping[str, TaughtPose]) -> dict[str, Pose6]:
    """The flange poses (base frame) of the taught view poses, by body (``part``, ``hole``;
    a body without one is looked at from wherever the arm is). The flange, not the TCP: a
    view taught before the TCP was calibrated still looks from the same place after."""
    out: dict[str, Pose6] = {}
    for body, name in VIEW_POSES.items():
        p = poses.get(name)
        if p is not None:
            t = pose_to_matrix(p.tcp_pose) @ invert(pose_to_matrix(p.tcp_offset))
            a, b, c, d, e, f = (float(v) for v in matrix_to_pose(t))
            out[body] = (a, b, c, d, e, f)
    return out
