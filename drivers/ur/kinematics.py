"""UR10 forward kinematics (standard DH), for checking joint targets against the workspace.

Only the driver's own limit checks use it; the controller does the real kinematics.
DH parameters: Universal Robots' published values for the UR10 (CB3 and e-Series alike to
the millimetre for this purpose).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from sdi_hw.geometry import matrix_to_pose, pose_to_matrix

UR10_D = (0.1273, 0.0, 0.0, 0.163941, 0.1157, 0.0922)
UR10_A = (0.0, -0.612, -0.5723, 0.0, 0.0, 0.0)
UR10_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)


def flange_matrix(q: Iterable[float]) -> np.ndarray:
    """4×4 base→flange transform for joint angles ``q`` (rad)."""
    t = np.eye(4)
    for theta, d, a, alpha in zip(q, UR10_D, UR10_A, UR10_ALPHA, strict=True):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        t = t @ np.array(
            [
                [ct, -st * ca, st * sa, a * ct],
                [st, ct * ca, -ct * sa, a * st],
                [0.0, sa, ca, d],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    return t


def tcp_pose(q: Iterable[float], tcp: Sequence[float]) -> np.ndarray:
    """UR pose of the TCP (offset ``tcp`` from the flange) for joints ``q``."""
    return matrix_to_pose(flange_matrix(q) @ pose_to_matrix(tcp))
