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


#: The nearest-branch solution is taken as is when no joint moves further than this from
#: ``qnear``; beyond it (a far target) every branch is compared.
FAST_BRANCH_MAX_RAD = 0.5


#: Near a wrist (q5 ≈ 0) or elbow (q3 ≈ 0) singularity both branches are close together, so
#: both are computed there rather than guessing.
SINGULAR_BRANCH_RAD = 0.2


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


def _wrapdist(a: float, b: float) -> float:
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def inverse_all(
    t06: ArrayLike,
    q6_default: float = 0.0,
    verify: bool = True,
    prefer: Array | None = None,
) -> list[Array]:
    """Every joint solution (up to 8) for the flange pose ``t06``; angles in (−π, π].

    ``verify`` checks each candidate by forward kinematics. With ``prefer`` only the wrist and
    elbow branches nearest those joint angles are computed, for both shoulders: two solutions,
    4× cheaper, which is what a motion stepping in small increments needs.
    """
    t = np.asarray(t06, float)
    d1, d4, d6 = D[0], D[3], D[5]
    a2, a3 = A[1], A[2]
    p05 = t @ np.array([0.0, 0.0, -d6, 1.0])
    r05 = math.hypot(p05[0], p05[1])
    if r05 < abs(d4):
        return []
    phi1 = math.atan2(p05[1], p05[0])
    phi2 = math.acos(max(-1.0, min(1.0, d4 / r05)))
    sols: list[Array] = []
    t60 = _inv(t)
    for s1 in (1.0, -1.0):  # both shoulders: near r05 ≈ d4 they are close together
        q1 = phi1 + s1 * phi2 + math.pi / 2
        s_1, c_1 = math.sin(q1), math.cos(q1)
        c5 = (t[0, 3] * s_1 - t[1, 3] * c_1 - d4) / d6
        if abs(c5) > 1.0 + 1e-9:
            continue
        c5 = max(-1.0, min(1.0, c5))
        s5s = (1.0, -1.0)
        if prefer is not None and math.acos(c5) > SINGULAR_BRANCH_RAD:
            s5s = (min(s5s, key=lambda s: _wrapdist(s * math.acos(c5), prefer[4])),)
        for s5 in s5s:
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
            s3s = (1.0, -1.0)
            if prefer is not None and math.acos(c3) > SINGULAR_BRANCH_RAD:
                s3s = (min(s3s, key=lambda s: _wrapdist(s * math.acos(c3), prefer[2])),)
            for s3 in s3s:
                q3 = s3 * math.acos(c3)
                q2 = -math.atan2(p13[1], -p13[0]) + math.asin(
                    max(-1.0, min(1.0, a3 * math.sin(q3) / n13))
                )
                t23 = _dh(1, q2) @ _dh(2, q3)
                t34 = _inv(t23) @ t14
                q4 = math.atan2(t34[1, 0], t34[0, 0])
                q = np.array([q1, q2, q3, q4, q5, q6])
                q = (q + math.pi) % (2 * math.pi) - math.pi
                if not verify or np.allclose(forward(q), t, atol=1e-6):
                    sols.append(q)
    _ = d1
    return sols


def inverse(t06: ArrayLike, qnear: Sequence[float] | ArrayLike) -> Array:
    """The joint solution for ``t06`` nearest ``qnear`` (each joint unwrapped by 2π towards it)."""
    qn = np.asarray(qnear, float)
    t = np.asarray(t06, float)
    near = [
        np.clip(qn + (q - qn + math.pi) % (2 * math.pi) - math.pi, Q_MIN, Q_MAX)
        for q in inverse_all(t, q6_default=float(qn[5]), verify=False, prefer=qn)
    ]
    near.sort(key=lambda q: float(np.max(np.abs(q - qn))))
    for q in near:
        if float(np.max(np.abs(q - qn))) < FAST_BRANCH_MAX_RAD and np.allclose(
            forward(q), t, atol=1e-6
        ):
            return q
    sols = inverse_all(t, q6_default=float(qn[5]), verify=False)
    ranked = []
    for q in sols:
        q = qn + (q - qn + math.pi) % (2 * math.pi) - math.pi
        q = np.clip(q, Q_MIN, Q_MAX)
        ranked.append((float(np.max(np.abs(q - qn))), q))
    ranked.sort(key=lambda x: x[0])
    for _, q in ranked:
        if np.allclose(forward(q), t, atol=1e-6):
            return q
    raise IKError("no inverse kinematics solution: the pose is out of reach")


def rotvec(r: Array) -> Array:
    """Rotation matrix → axis-angle vector (norm ≤ π); cheap enough for every cycle."""
    tr = (r[0, 0] + r[1, 1] + r[2, 2] - 1.0) * 0.5
    angle = math.acos(max(-1.0, min(1.0, tr)))
    v = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    if angle < 1e-9:
        return v * 0.5
    if math.pi - angle > 1e-6:
        return v * (angle / (2.0 * math.sin(angle)))
    # near π: the axis from the symmetric part, sign from the largest diagonal element
    b = (r + r.T) * 0.5 - np.eye(3) * math.cos(angle)
    i = int(np.argmax(np.diag(b)))
    axis = b[:, i] / math.sqrt(max(b[i, i], 1e-18))
    if axis @ v < 0:
        axis = -axis
    return axis / np.linalg.norm(axis) * angle


def matrix_to_pose(t: Array) -> Array:
    """4×4 → UR pose ``[x, y, z, rx, ry, rz]``."""
    return np.concatenate([t[:3, 3], rotvec(t[:3, :3])])
