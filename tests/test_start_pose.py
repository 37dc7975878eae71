"""A run starts from ``[poses].home`` (executive/start_pose.py): refused, naming the distance
and what to do, when the flange is away from it; a cell file without ``home`` is not checked."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sdi_hw.config.commissioning import TaughtPose
from sdi_hw.executive.errors import NotAtHome
from sdi_hw.executive.start_pose import HOME_TOL_DEG, HOME_TOL_M, check_at_home
from sdi_hw.geometry import matrix_to_pose, pose_to_matrix, rotation_about_axis, se3

TCP = (0.0, 0.0, 0.212, 0.0, 0.0, 0.0)
HOME_TCP = (0.45, -0.25, 0.288, math.pi, 0.0, 0.0)
POSES = {"home": TaughtPose(tcp_pose=HOME_TCP, tcp_offset=TCP)}


def moved(dx_m: float = 0.0, turn_deg: float = 0.0) -> list[float]:
    """Home's TCP pose shifted along x and turned about the tool's x."""
    t = pose_to_matrix(HOME_TCP) @ se3(rotation_about_axis((1.0, 0, 0), math.radians(turn_deg)))
    t[0, 3] += dx_m
    return [float(v) for v in matrix_to_pose(t)]


def test_at_home_or_without_a_home_the_run_may_start() -> None:
    check_at_home(HOME_TCP, TCP, POSES)
    check_at_home(moved(0.5 * HOME_TOL_M, 0.5 * HOME_TOL_DEG), TCP, POSES)
    check_at_home(moved(1.0), TCP, {})


def test_the_flange_is_compared_whatever_the_tcp_offset_then() -> None:
    # The same flange pose, read with a TCP 2 mm longer (after `sdi calibrate tcp`).
    longer = (0.0, 0.0, 0.214, 0.0, 0.0, 0.0)
    flange = pose_to_matrix(HOME_TCP) @ np.linalg.inv(pose_to_matrix(TCP))
    check_at_home(matrix_to_pose(flange @ pose_to_matrix(longer)), longer, POSES)


@pytest.mark.parametrize(
    ("dx_m", "turn_deg", "needle"),
    [(0.389, 0.0, "389 mm and 0 deg"), (0.0, 2 * HOME_TOL_DEG, "and 10 deg")],
)
def test_away_from_home_the_run_is_refused_saying_how_far(
    dx_m: float, turn_deg: float, needle: str
) -> None:
    with pytest.raises(NotAtHome, match="jog it home") as info:
        check_at_home(moved(dx_m, turn_deg), TCP, POSES)
    assert needle in str(info.value) and "[poses].home" in str(info.value)
