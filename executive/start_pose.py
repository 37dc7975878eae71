"""A run starts from the cell's safe start, ``[poses].home``.

The executive's first move goes in a straight line from wherever the arm is to the part's
view, and from anywhere else that line can sweep through the fixtures: on the simulated cell,
a run started with the fingertips 12 mm over the table (where the touch-offs leave them) hit
the part's holder at 305 N in ``locate_part`` (a protective stop, the part knocked out). So a
run is refused, before anything moves, when the flange is farther than these from home's; a
cell file without ``home`` starts from wherever the arm is, as before.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from sdi_hw.config.commissioning import TaughtPose
from sdi_hw.executive.errors import NotAtHome
from sdi_hw.geometry import angle_between_rotations, invert, pose_to_matrix

#: How far from home the flange may be when a run starts (m, deg): a jog's worth of slack.
HOME_TOL_M = 0.02
HOME_TOL_DEG = 5.0


def check_at_home(
    tcp_pose: Sequence[float] | np.ndarray,
    tcp_in_flange: Sequence[float],
    poses: Mapping[str, TaughtPose],
) -> None:
    """Raise ``NotAtHome`` (what to do, the distance) unless the arm, its TCP at ``tcp_pose``
    for the offset ``tcp_in_flange``, is at ``poses["home"]``; nothing when there is none."""
    home = poses.get("home")
    if home is None:
        return
    now = pose_to_matrix(tcp_pose) @ invert(pose_to_matrix(tcp_in_flange))
    want = pose_to_matrix(home.tcp_pose) @ invert(pose_to_matrix(home.tcp_offset))
    off_m = float(np.linalg.norm(now[:3, 3] - want[:3, 3]))
    off_deg = math.degrees(float(angle_between_rotations(now[:3, :3], want[:3, :3])))
    if off_m > HOME_TOL_M or off_deg > HOME_TOL_DEG:
        raise NotAtHome(
            f"the arm is {1000 * off_m:.0f} mm and {off_deg:.0f} deg from [poses].home (a run "
            f"starts within {1000 * HOME_TOL_M:.0f} mm and {HOME_TOL_DEG:.0f} deg of it): jog "
            "it home with the pendant, clear of the fixtures, then start again"
        )
