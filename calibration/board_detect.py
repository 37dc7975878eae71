"""The ChArUco board in a frame, for ``sdi calibrate camera`` and ``hand-eye``: its corners
found (``cv2.aruco.CharucoDetector``) and matched to their board coordinates, a board pose
from them (``cv2.solvePnP``), the reprojection residuals of a pose.

Board coordinates are OpenCV's (``sdi_hw.charuco``): origin at the chequered area's top-left
corner, x right, y down, z into the print; metres, as the cell file's ``[camera.board]``
says the board was printed.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from sdi_hw.charuco import charuco_board
from sdi_hw.config.camera import CharucoBoardSpec, Intrinsics
from sdi_hw.drivers.camera.tags import camera_matrix
from sdi_hw.geometry import se3

Array = NDArray[np.float64]

#: A view with fewer ChArUco corners than this is not used (a pose from a few corners is
#: poor and a handful says little about the lens).
MIN_CORNERS = 12


@dataclass(frozen=True)
class BoardView:
    """The board's corners seen from one arm pose: board coordinates (N, 3), image points
    (N, 2, px, averaged over the frames taken there), corner ids, and the flange pose in the
    base (4×4) when the frames were taken; ``pose`` is its index in the plan."""

    obj: NDArray[np.float32]
    img: NDArray[np.float32]
    ids: NDArray[np.int32]
    t_base_flange: Array
    pose: int
    frames: int = 1
    #: The frames' size (width, height), when known.
    size: tuple[int, int] | None = None

    @property
    def corners(self) -> int:
        return len(self.ids)


class BoardFinder:
    """Finds the board of ``spec`` in grey frames; one thread at a time."""

    def __init__(self, spec: CharucoBoardSpec) -> None:
        self.spec = spec
        self.board = charuco_board(spec)
        self._detector = cv2.aruco.CharucoDetector(self.board)

    def find(self, grey: NDArray[np.uint8]) -> tuple[NDArray[np.int32], NDArray[np.float32]]:
        """Corner ids (N,) and image points (N, 2) seen in ``grey`` (N may be 0)."""
        corners, ids, _, _ = self._detector.detectBoard(grey)
        if ids is None or corners is None or len(ids) == 0:
            return np.zeros(0, np.int32), np.zeros((0, 2), np.float32)
        return ids.reshape(-1).astype(np.int32), corners.reshape(-1, 2).astype(np.float32)

    def object_points(self, ids: NDArray[np.int32]) -> NDArray[np.float32]:
        """The board coordinates of corners ``ids`` (N, 3)."""
        return np.asarray(self.board.getChessboardCorners(), np.float32)[ids]

    def usable(self, ids: NDArray[np.int32], img: NDArray[np.float32]) -> bool:
        """Enough corners, not all on one line (a pose needs a plane's worth)."""
        if len(ids) < MIN_CORNERS:
            return False
        return not self.board.checkCharucoCornersCollinear(ids.reshape(-1, 1))


def board_pose(obj: NDArray[np.float32], img: NDArray[np.float32], intr: Intrinsics) -> Array:
    """The board's frame in the camera's optical frame (4×4) from its corners."""
    ok, rvec, tvec = cv2.solvePnP(obj, img, camera_matrix(intr), np.asarray(intr.dist, float))
    if not ok:
        raise ValueError("solvePnP found no pose")
    r, _ = cv2.Rodrigues(rvec)
    return se3(r, tvec.reshape(3))


def reprojection(
    obj: NDArray[np.float32], img: NDArray[np.float32], t_cam_board: Array, intr: Intrinsics
) -> Array:
    """Projected minus seen image points (N, 2, px) for the board at ``t_cam_board``."""
    rvec, _ = cv2.Rodrigues(np.asarray(t_cam_board[:3, :3], float))
    px, _ = cv2.projectPoints(
        np.asarray(obj, float),
        rvec,
        np.asarray(t_cam_board[:3, 3], float),
        camera_matrix(intr),
        np.asarray(intr.dist, float),
    )
    return np.asarray(px.reshape(-1, 2) - img, float)
