"""The small protocol through which every device fake sees the cell.

Inputs come from the fakes that act: the UR fake sets the flange pose, the 2F fake sets the
finger opening it is driving towards. Outputs go to the fakes that sense: the FT 300 fake reads
the wrist wrench, the webcam fake reads the camera pose and the poses of tagged bodies, the
2F fake reads back the opening the fingers actually reached (an object between them stops
them). The UR fake also reads the wrist wrench, for its protective stop.

All calls are thread-safe and cheap (a physics world steps in its own thread and hands over
the latest state under a lock). Poses are 4×4 homogeneous matrices in the robot base frame,
lengths in metres, forces in N, torques in N·m.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from sdi_hw.config.camera import CharucoBoardSpec

Array = NDArray[np.float64]


@dataclass(frozen=True)
class TaggedBody:
    """A body carrying an AprilTag: the tag's pose (tag frame in base) and edge length."""

    name: str
    tag_id: int
    size_m: float
    t_base_tag: Array


@dataclass(frozen=True)
class PrintedBoard:
    """A calibration board lying in the cell: what is printed on it and where it lies (its
    frame in base: origin at the sheet's centre, z out of the printed face, x right and y up
    as printed). Only the webcam fake reads the pose; a calibration never learns it."""

    name: str
    spec: CharucoBoardSpec
    t_base_board: Array


@dataclass(frozen=True)
class WorldSnapshot:
    """Ground truth for tests (never read by a fake to answer a client)."""

    time_s: float
    t_base_flange: Array
    finger_opening_m: float
    wrench_sensor: Array
    t_base_part: Array
    part_grasped: bool
    part_inserted: bool
    part_dropped: bool
    contacts: list[str] = field(default_factory=list)


@runtime_checkable
class CellWorld(Protocol):
    """What a device fake may ask of, or tell, the world."""

    # --- the arm (UR fake) --------------------------------------------------------------
    def set_flange_pose(self, t_base_flange: Array) -> None:
        """The commanded flange pose this instant (the arm's forward kinematics)."""

    def flange_pose(self) -> Array:
        """The flange pose the world last accepted."""

    # --- the gripper (2F fake) ----------------------------------------------------------
    def set_finger_target(self, opening_m: float) -> None:
        """The opening (distance between finger pads) the gripper is driving towards now."""

    def finger_opening(self) -> float:
        """The opening the fingers actually have (stopped by an object while closing)."""

    def finger_setpoint(self) -> float:
        """Where the finger servo drives the fingers now: the target, ramped at the finger
        speed in the world's own time. Fingers that lag it are blocked; fingers that lag only
        the target may just be late (a host stall that the world's time has not yet made up)."""

    # --- the wrist sensor (FT 300 fake, UR fake's protective stop) ----------------------
    def wrist_wrench(self) -> Array:
        """[Fx, Fy, Fz, Mx, My, Mz] the tool puts on the sensor, in the sensor (= flange) frame.

        That is the sum of the external loads on the tool and what it holds (gravity, contacts),
        moments about the sensor origin: a tool hanging straight down reads Fz = +m·g.
        """

    # --- the camera (webcam fake) -------------------------------------------------------
    def camera_pose(self) -> Array:
        """The camera's optical frame (z forward, x right, y down) in the base frame."""

    def tagged_bodies(self) -> list[TaggedBody]:
        """Every tag in the cell with its current pose."""

    def boards(self) -> list[PrintedBoard]:
        """Every calibration board lying in the cell (fixed: they do not move)."""

    # --- ground truth -------------------------------------------------------------------
    def snapshot(self) -> WorldSnapshot:
        """The world's whole state, for tests and run reports."""
