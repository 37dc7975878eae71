"""UR10 forward and inverse kinematics from the Denavit–Hartenberg parameters.

Standard DH convention, the parameters UR publishes for the UR10 (CB3). Forward kinematics gives
the flange (tool0) pose in the base frame; inverse kinematics is the closed-form 8-solution
method for the UR geometry (three parallel middle axes), the solution nearest ``qnear`` chosen.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

#: UR10 DH parameters (m, rad).
D = (0.1273, 0.0, 0.0, 0.163941, 0.1157, 0.0922)
A = (0.0, -0.612, -0.5723, 0.0, 0.0, 0.0)
ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)

#: UR10 joint position limits (rad): every joint turns ±360°.
Q_MIN = np.full(6, -2 * math.pi)
Q_MAX = np.full(6, 2 * math.pi)
#: UR10 joint speed limits (rad/s): 120°/s for base and shoulder, 180°/s for the others.
QD_MAX = np.radians([120.0, 120.0, 180.0, 180.0, 180.0, 180.0])


class IKError(ValueError):
    """No joint solution reaches the pose (out of reach or a singular wrist)."""


def _dh(i: int, theta: float) -> Array:
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(ALPHA[i]), math.sin(ALPHA[i])
    return np.array(
        [
            [ct, -st * ca, st * sa, A[i] * ct],
            [st, ct * ca, -ct * sa, A[i] * st],
            [0.0, sa, ca, D[i]],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def forward(q: ArrayLike) -> Array:
    """Flange pose (4×4, base frame) for joint positions ``q`` (rad)."""
    qs = np.asarray(q, float)
    t = np.eye(4)
    for i in range(6):
        t = t @ _dh(i, float(qs[i]))
    return t


def _inv(t: Array) -> Array:
    out = np.eye(4)
    r = t[:3, :3]
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ t[:3, 3]
    return out


def inverse_all(t06: ArrayLike, q6_default: float = 0.0) -> list[Array]:
    """Every joint solution (up to 8) for the flange pose ``t06``; angles in (−π, π]."""
    t = np.asarray(t06, float)
    d1, d4, d5, d6 = D[0], D[3], D[4], D[5]
    a2, a3 = A[1], A[2]
    p05 = t @ np.array([0.0, 0.0, -d6, 1.0])
    r05 = math.hypot(p05[0], p05[1])
    if r05 < abs(d4):
        return []
    phi1 = math.atan2(p05[1], p05[0])
    phi2 = math.acos(max(-1.0, min(1.0, d4 / r05)))
    sols: list[Array] = []
    t60 = _inv(t)
    for s1 in (1.0, -1.0):
        q1 = phi1 + s1 * phi2 + math.pi / 2
        s_1, c_1 = math.sin(q1), math.cos(q1)
        c5 = (t[0, 3] * s_1 - t[1, 3] * c_1 - d4) / d6
        if abs(c5) > 1.0 + 1e-9:
            continue
        c5 = max(-1.0, min(1.0, c5))
        for s5 in (1.0, -1.0):
            q5 = s5 * math.acos(c5)
            sin5 = math.sin(q5)
            if abs(sin5) < 1e-9:
                q6 = q6_default
            else:
                q6 = math.atan2(
                    (-t60[1, 0] * s_1 + t60[1, 1] * c_1) / sin5,
                    (t60[0, 0] * s_1 - t60[0, 1] * c_1) / sin5,
                )
            t01 = _dh(0, q1)
            t45 = _dh(4, q5)
            t56 = _dh(5, q6)
            t14 = _inv(t01) @ t @ _inv(t45 @ t56)
            p13 = t14 @ np.array([0.0, -d4, 0.0, 1.0]) - np.array([0.0, 0.0, 0.0, 1.0])
            n13 = float(np.linalg.norm(p13[:3]))
            c3 = (n13**2 - a2**2 - a3**2) / (2 * a2 * a3)
            if abs(c3) > 1.0 + 1e-9:
                continue
            c3 = max(-1.0, min(1.0, c3))
            for s3 in (1.0, -1.0):
                q3 = s3 * math.acos(c3)
                q2 = -math.atan2(p13[1], -p13[0]) + math.asin(
                    max(-1.0, min(1.0, a3 * math.sin(q3) / n13))
                )
                t23 = _dh(1, q2) @ _dh(2, q3)
                t34 = _inv(t23) @ t14
                q4 = math.atan2(t34[1, 0], t34[0, 0])
                q = np.array([q1, q2, q3, q4, q5, q6])
                q = (q + math.pi) % (2 * math.pi) - math.pi
                if np.allclose(forward(q), t, atol=1e-6):
                    sols.append(q)
    _ = d1
    return sols


def inverse(t06: ArrayLike, qnear: Sequence[float] | ArrayLike) -> Array:
    """The joint solution for ``t06`` nearest ``qnear`` (each joint unwrapped by 2π towards it)."""
    qn = np.asarray(qnear, float)
    sols = inverse_all(t06, q6_default=float(qn[5]))
    if not sols:
        raise IKError("no inverse kinematics solution: the pose is out of reach")
    best: Array | None = None
    best_d = math.inf
    for q in sols:
        q = qn + (q - qn + math.pi) % (2 * math.pi) - math.pi
        q = np.clip(q, Q_MIN, Q_MAX)
        dist = float(np.max(np.abs(q - qn)))
        if dist < best_d:
            best, best_d = q, dist
    assert best is not None
    return best
