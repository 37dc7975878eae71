"""The operator's part in the calibrations on the simulated cell, and their results against
its hidden truth (shared by the tests and ``bench/calibration*.py``).

Before the camera and hand-eye calibrations the operator jogs the arm until the camera sees
the whole board; here the arm's TCP is moved to the flange pose ``sdi sim --json`` prints as
``board_view`` (only tests and benches use it; the procedures find the board themselves).
Before the touch-offs (``tcp``, ``gripper``) the fingertips are left over a clear patch of table.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from sdi_hw.calibration import motion
from sdi_hw.config.cell import load_cell_config
from sdi_hw.executive.cell import connect_arm
from sdi_hw.geometry import invert, matrix_to_pose, pose_to_matrix

#: The figures (issue 15).
CAMERA_GOALS = {"focal_rel": 0.005, "principal_px": 2.0}
HAND_EYE_GOALS = {"position_mm": 1.0, "rotation_deg": 0.2}
#: Where the operator leaves the fingertips for the touch-offs: 12 mm above a clear patch of
#: the simulated cell's table (its plane is 50 mm below the working surface; the procedures
#: ask for 10 to 50 mm, and the first touch comes down that far at 2 mm/s), 150 mm and more
#: from the hole's fixture and the part's holder, which stand 50 mm proud of it (the tilted
#: tool's palm sweeps out to the side).
TABLE_SPOT = (0.60, -0.10, -0.05 + 0.012)


async def jog_over_board(cfg_path: Path, board_view: list[float]) -> None:
    """Move the arm so the camera is straight over the board (``board_view``: the flange)."""
    cfg = load_cell_config(cfg_path)
    tcp = matrix_to_pose(pose_to_matrix(board_view) @ pose_to_matrix(cfg.ur.tcp))
    async with contextlib.AsyncExitStack() as stack:
        arm = await connect_arm(cfg.ur, stack)
        await motion.move_to(arm, [float(v) for v in tcp], 0.25, 0.8)


#: The height (base z, m) an operator lifts the fingertips to before crossing the cell: above
#: the part's holder and the hole's fixture with the tool pointing down.
CROSSING_Z_M = 0.25


async def jog_to_table(cfg_path: Path) -> None:
    """What the operator does with the pendant before the touch-offs: up, over the clear
    patch, down (a straight line from the board's view passes low beside the part)."""
    cfg = load_cell_config(cfg_path)
    async with contextlib.AsyncExitStack() as stack:
        arm = await connect_arm(cfg.ur, stack)
        pose = [float(v) for v in arm.tcp_pose()]
        pose[2] = max(pose[2], CROSSING_Z_M)
        await motion.move_to(arm, pose, 0.2, 0.5)
        pose[:2] = TABLE_SPOT[:2]
        await motion.move_to(arm, pose, 0.2, 0.5)
        pose[2] = TABLE_SPOT[2]
        await motion.move_to(arm, pose, 0.2, 0.5)


async def tcp_pose_now(cfg_path: Path) -> list[float]:
    """The arm's TCP pose as the controller reports it (the pendant's readout)."""
    cfg = load_cell_config(cfg_path)
    async with contextlib.AsyncExitStack() as stack:
        arm = await connect_arm(cfg.ur, stack)
        return [float(v) for v in arm.tcp_pose()]


async def jog_home(cfg_path: Path, home: list[float]) -> None:
    """What the operator does after the calibrations, before the first run: straight up from
    wherever they left the arm, then over to the start pose (a run's first move goes from
    where the arm is to the part's view, and from low over the table it sweeps the holder)."""
    cfg = load_cell_config(cfg_path)
    async with contextlib.AsyncExitStack() as stack:
        arm = await connect_arm(cfg.ur, stack)
        up = [float(v) for v in arm.tcp_pose()]
        up[2] = max(up[2], home[2])
        await motion.move_to(arm, up, 0.2, 0.5)
        await motion.move_to(arm, home, 0.2, 0.5)


def camera_errors(got: dict[str, Any], truth: dict[str, Any]) -> dict[str, float]:
    """``{"focal_rel", "principal_px"}``: the worse of fx, fy and of cx, cy."""
    return {
        "focal_rel": max(abs(got["fx"] / truth["fx"] - 1), abs(got["fy"] / truth["fy"] - 1)),
        "principal_px": max(abs(got["cx"] - truth["cx"]), abs(got["cy"] - truth["cy"])),
    }


def hand_eye_errors(got: list[float], truth: list[float]) -> dict[str, float]:
    """``{"position_mm", "rotation_deg"}`` of the found ``cam_in_flange`` from the truth."""
    e = invert(pose_to_matrix(truth)) @ pose_to_matrix(got)
    return {
        "position_mm": 1000 * float(np.linalg.norm(e[:3, 3])),
        "rotation_deg": float(np.degrees(Rotation.from_matrix(e[:3, :3]).magnitude())),
    }
