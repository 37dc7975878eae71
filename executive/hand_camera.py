"""A camera on the hand behind the executive's ``VisionPort``: look from a view pose, come back.

The simulated cell's camera rides on the flange and sees neither tag from the start pose; its
``sdi sim --json`` line gives a flange pose per body from which it does (``views``). Before
each sighting the arm goes there, lets it settle and locates; it stays there. The step after
a look begins with a linear move of its own (the grasp's to above the part, the approach's
over the hole), so going back first would only cost a move each way: 4 s of the card's run
(``sdi_hw.executive.options.HAND_CAMERA`` and ``HAND_CAMERA_VIEW``: the sighting's age and
the view moves).
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable, Mapping, Sequence
from typing import Any

import numpy as np

from sdi_hw.drivers.camera.camera import Camera
from sdi_hw.executive.options import HAND_CAMERA_VIEW, ViewMotion
from sdi_hw.executive.ports import LocatedLike
from sdi_hw.geometry import matrix_to_pose, pose_to_matrix

#: Frames of the last look (``locate_placed``): the locator's ``min_sightings`` (3) and two to
#: spare; a third of a second at 15 fps, where a sighting averages ten.
PLACED_FRAMES = 5


class ViewingVision:
    """The tag locator behind the executive's ``VisionPort``, for a camera on the hand.

    ``views`` holds a view pose (a flange pose in the base frame) per body; with none for a
    body the camera is assumed to see it from where the arm is.

    The camera streams only while a look is on (it starts as the arm sets off for the view and
    stops once the sighting is in): between looks nobody needs its frames, and decoding 1080p
    at 15 fps cost the host a tenth of a core for the whole run.
    """

    def __init__(
        self,
        arm: Any,
        locator: Any,
        tcp_in_flange: np.ndarray,
        views: Mapping[str, Sequence[float]],
        camera: Camera | None = None,
        motion: ViewMotion = HAND_CAMERA_VIEW,
    ) -> None:
        self.arm, self.locator, self.camera, self.motion = arm, locator, camera, motion
        self.views = {k: pose_to_matrix(v) @ tcp_in_flange for k, v in views.items()}

    async def _look(self, name: str, locate: Callable[[], Awaitable[Any]]) -> Any:
        m = self.motion
        if self.camera is not None:
            await self.camera.start()
        try:
            view = self.views.get(name)
            if view is not None:
                await self.arm.move_l(matrix_to_pose(view), m.speed_m_s, m.accel_m_s2)
                await asyncio.sleep(m.settle_s)
            return await locate()
        finally:
            if self.camera is not None:
                await self.camera.stop()

    async def locate_part(self) -> LocatedLike:
        return await self._look("part", self.locator.locate_part)

    async def locate_hole(self) -> LocatedLike:
        return await self._look("hole", self.locator.locate_hole)

    async def locate_placed(self) -> tuple[LocatedLike, LocatedLike]:
        """The last look (after the release): from the hole's view, where the part lying in
        its pocket shows its tag beside the hole's, over ``PLACED_FRAMES`` frames."""
        return await self._look("hole", lambda: self.locator.locate_placed(PLACED_FRAMES))
