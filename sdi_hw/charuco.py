"""The ChArUco calibration board as OpenCV knows it, shared by the webcam fake (which prints
it) and the calibrations (which detect it): one board per ``CharucoBoardSpec``.

OpenCV's board frame has its origin at the chequered area's top-left corner as printed, x to
the right, y down, z into the print; the sheet's frame (``fakes.world.base.PrintedBoard``,
like a tag's) has its origin at the centre, x right, y up, z out of the print.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from sdi_hw.config.camera import CharucoBoardSpec


def charuco_board(spec: CharucoBoardSpec) -> cv2.aruco.CharucoBoard:
    """OpenCV's board for ``spec``."""
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, spec.dictionary))
    return cv2.aruco.CharucoBoard(
        (spec.squares_x, spec.squares_y), spec.square_m, spec.marker_m, dictionary
    )


def opencv_in_sheet(spec: CharucoBoardSpec) -> NDArray[np.float64]:
    """OpenCV's board frame in the sheet's frame (4×4): half a turn about x, moved to the
    chequered area's top-left corner."""
    w, h = spec.size_m
    t = np.eye(4)
    t[:3, :3] = np.diag([1.0, -1.0, -1.0])
    t[:3, 3] = (-w / 2, h / 2, 0.0)
    return t
