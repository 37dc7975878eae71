"""The ChArUco board's printed texture, as the webcam fake draws it (``TagRenderer``).

The image is ``cv2.aruco.CharucoBoard.generateImage`` for the board's spec, on a white paper
margin of ``MARGIN_SQUARES`` squares, at a resolution picked from how far away the board is
(about one texel per image pixel, so that neither aliasing nor blur shifts its corners),
mapped to the renderer's grey levels.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np
from numpy.typing import NDArray

from sdi_hw.charuco import charuco_board
from sdi_hw.config.camera import CharucoBoardSpec

Image = NDArray[np.uint8]

#: White paper around the chequered area, in squares.
MARGIN_SQUARES = 0.5
#: Texture resolution bounds (pixels per square) and the step it is picked in.
MIN_PX_PER_SQUARE, MAX_PX_PER_SQUARE, PX_STEP = 8, 160, 4


def paper_half_m(spec: CharucoBoardSpec) -> tuple[float, float]:
    """Half the printed sheet's extents (m): the chequered area and its margin."""
    w, h = spec.size_m
    m = MARGIN_SQUARES * spec.square_m
    return w / 2 + m, h / 2 + m


def px_per_square(spec: CharucoBoardSpec, fx: float, depth_m: float) -> int:
    """The texture resolution for a board ``depth_m`` ahead of a lens of focal ``fx`` px."""
    want = fx * spec.square_m / max(depth_m, 0.02)
    step = PX_STEP * int(np.ceil(want / PX_STEP))
    return int(np.clip(step, MIN_PX_PER_SQUARE, MAX_PX_PER_SQUARE))


@functools.lru_cache(maxsize=16)
def board_texture(spec: CharucoBoardSpec, pps: int, black: float, white: float) -> Image:
    """The printed sheet at ``pps`` pixels per square, black and white at these grey levels."""
    board = charuco_board(spec)
    img = board.generateImage((spec.squares_x * pps, spec.squares_y * pps), marginSize=0)
    m = round(MARGIN_SQUARES * pps)
    img = cv2.copyMakeBorder(img, m, m, m, m, cv2.BORDER_CONSTANT, value=255)
    tex = np.clip(black + (white - black) * (img / 255.0), 0, 255).round().astype(np.uint8)
    tex.setflags(write=False)
    return tex
