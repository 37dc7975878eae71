"""Forward and inverse kinematics of the UR arms from their Denavit–Hartenberg parameters.

Standard DH convention with the parameters Universal Robots publishes for each model
(:mod:`~sdi_hw.fakes.ur.models`). Forward kinematics gives the flange (tool0) pose in the base
frame; inverse kinematics is the closed-form 8-solution method for the UR geometry (three
parallel middle axes), the solution nearest ``qnear`` chosen. One :class:`Kinematics` per
model (:func:`for_model`); the rotation helpers at the bottom are the same for every model.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sdi_hw.fakes.ur.errors import IKError
from sdi_hw.fakes.ur.models import ALPHA, RobotModel, get_model

Array = NDArray[np.float64]

#: The nearest-branch solution is taken as is when no joint moves further than this from
#: ``qnear``; beyond it (a far target) every branch is compared.
FAST_BRANCH_MAX_RAD = 0.5


#: Near a wrist (q5 ≈ 0) or elbow (q3 ≈ 0) singularity both branches are close together, so
#: both are computed there rather than guessing.
SINGULAR_BRANCH_RAD = 0.2


#: cos α and sin α of each joint (math.cos(π/2) ≈ 6e-17, as the DH product in numpy has it).
_CA = tuple(math.cos(al) for al in ALPHA)
_SA = tuple(math.sin(al) for al in ALPHA)
_TWO_PI = 2 * math.pi
#: Every joint of every model turns ±360°.
_Q_LIM = 2 * math.pi

# The kinematics run every controller cycle (500 Hz), so they work on plain floats: a rigid
# transform is a flat 12-tuple, the top three rows of the 4×4 in row order
# ``(r00, r01, r02, px, r10, r11, r12, py, r20, r21, r22, pz)``. A numpy call on a 4×4 costs
# 1–10 µs of overhead; these cost a fraction of that and give the same numbers (to rounding).
T12 = tuple[float, float, float, float, float, float, float, float, float, float, float, float]


def _mul12(x: T12, y: T12) -> T12:
    x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11 = x
    y0, y1, y2, y3, y4, y5, y6, y7, y8, y9, y10, y11 = y
    return (
        x0 * y0 + x1 * y4 + x2 * y8,
        x0 * y1 + x1 * y5 + x2 * y9,
        x0 * y2 + x1 * y6 + x2 * y10,
        x0 * y3 + x1 * y7 + x2 * y11 + x3,
        x4 * y0 + x5 * y4 + x6 * y8,
        x4 * y1 + x5 * y5 + x6 * y9,
        x4 * y2 + x5 * y6 + x6 * y10,
        x4 * y3 + x5 * y7 + x6 * y11 + x7,
        x8 * y0 + x9 * y4 + x10 * y8,
        x8 * y1 + x9 * y5 + x10 * y9,
        x8 * y2 + x9 * y6 + x10 * y10,
        x8 * y3 + x9 * y7 + x10 * y11 + x11,
    )


def _inv12(x: T12) -> T12:
    r0, r1, r2, px, r3, r4, r5, py, r6, r7, r8, pz = x
    return (
        r0, r3, r6, -(r0 * px + r3 * py + r6 * pz),
        r1, r4, r7, -(r1 * px + r4 * py + r7 * pz),
        r2, r5, r8, -(r2 * px + r5 * py + r8 * pz),
    )  # fmt: skip


def _to12(t: Array) -> T12:
    r = t.tolist()
    a, b, c = r[0], r[1], r[2]
    return (a[0], a[1], a[2], a[3], b[0], b[1], b[2], b[3], c[0], c[1], c[2], c[3])


def _close12(f: T12, t: T12) -> bool:
    """``np.allclose(f, t, atol=1e-6)`` (rtol 1e-5) over the 12 entries (the last row of both
    is exactly 0 0 0 1)."""
    for a, b in zip(f, t, strict=True):
        if not abs(a - b) <= 1e-6 + 1e-5 * abs(b):
            return False
    return True


def _wrapdist(a: float, b: float) -> float:
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def _near(q: list[float], qn: list[float]) -> list[float]:
    """Each joint of ``q`` unwrapped by 2π towards ``qn``, clipped to the joint limits."""
    pi, two_pi, lim = math.pi, _TWO_PI, _Q_LIM
    return [min(lim, max(-lim, b + (a - b + pi) % two_pi - pi)) for a, b in zip(q, qn, strict=True)]


def _dev(q: list[float], qn: list[float]) -> float:
    return max(abs(a - b) for a, b in zip(q, qn, strict=True))


class Kinematics:
    """One model's forward and inverse kinematics (its DH lengths; every joint ±2π)."""

    def __init__(self, model: RobotModel) -> None:
        self.model = model
        #: DH d and a (m) and α (rad) of joints 1–6.
        self.D = model.d
        self.A = model.a
        self.ALPHA = ALPHA
        #: Joint position limits (rad): every joint of every model turns ±360°.
        self.Q_MIN = np.full(6, -_Q_LIM)
        self.Q_MAX = np.full(6, _Q_LIM)
        #: Joint speed limits (rad/s).
        self.QD_MAX = np.radians(model.qd_max_deg_s)
        self._last_fk: tuple[tuple[float, ...], T12] | None = None

    def _dh12(self, i: int, theta: float) -> T12:
        ct, st = math.cos(theta), math.sin(theta)
        ca, sa, a = _CA[i], _SA[i], self.A[i]
        return (
            ct,
            -st * ca,
            st * sa,
            a * ct,
            st,
            ct * ca,
            -ct * sa,
            a * st,
            0.0,
            sa,
            ca,
            self.D[i],
        )

    def _forward12(self, q: Sequence[float]) -> T12:
        """Flange pose for ``q`` as a 12-tuple: the DH chain accumulated column by column.

        Each joint's ``Rz(θ)·Tz(d)·Tx(a)·Rx(α)`` applied to the running frame (columns x, y, z,
        origin p): p += d·z; (x, y) turn by θ about z; p += a·x; then the α turn of (y, z).
        """
        xx, xy, xz = 1.0, 0.0, 0.0
        yx, yy, yz = 0.0, 1.0, 0.0
        zx, zy, zz = 0.0, 0.0, 1.0
        px = py = pz = 0.0
        dd, aa = self.D, self.A
        for i in range(6):
            th = q[i]
            c, s = math.cos(th), math.sin(th)
            d, a, ca, sa = dd[i], aa[i], _CA[i], _SA[i]
            px, py, pz = px + d * zx, py + d * zy, pz + d * zz
            xx, xy, xz, yx, yy, yz = (
                c * xx + s * yx, c * xy + s * yy, c * xz + s * yz,
                c * yx - s * xx, c * yy - s * xy, c * yz - s * xz,
            )  # fmt: skip
            px, py, pz = px + a * xx, py + a * xy, pz + a * xz
            if sa != 0.0:
                yx, yy, yz, zx, zy, zz = (
                    ca * yx + sa * zx, ca * yy + sa * zy, ca * yz + sa * zz,
                    ca * zx - sa * yx, ca * zy - sa * yy, ca * zz - sa * yz,
                )  # fmt: skip
        return (xx, yx, zx, px, xy, yy, zy, py, xz, yz, zz, pz)

    def _forward12_memo(self, q: list[float]) -> T12:
        """:meth:`_forward12` remembering the last answer: a cycle asks twice for the same q (the
        inverse kinematics' check of its answer, then the world push)."""
        key = tuple(q)
        last = self._last_fk
        if last is not None and last[0] == key:
            return last[1]
        f = self._forward12(key)
        self._last_fk = (key, f)
        return f

    def forward(self, q: ArrayLike) -> Array:
        """Flange pose (4×4, base frame) for joint positions ``q`` (rad)."""
        f = self._forward12_memo(np.asarray(q, float).tolist())
        return np.array([f[0:4], f[4:8], f[8:12], (0.0, 0.0, 0.0, 1.0)])

    def _solutions(
        self, t: T12, q6_default: float, prefer: Sequence[float] | None
    ) -> list[list[float]]:
        """The closed-form branches for pose ``t`` (angles wrapped to (−π, π]), unverified.

        Both shoulders; with ``prefer`` only the wrist and elbow branch nearest it (both of them
        near a wrist or elbow singularity).
        """
        d4, d6 = self.D[3], self.D[5]
        a2, a3 = self.A[1], self.A[2]
        dh12 = self._dh12
        r00, r01, r02, px, r10, r11, r12, py = t[:8]
        p05x, p05y = px - d6 * r02, py - d6 * r12
        r05 = math.hypot(p05x, p05y)
        if r05 < abs(d4):
            return []
        phi1 = math.atan2(p05y, p05x)
        phi2 = math.acos(max(-1.0, min(1.0, d4 / r05)))
        pi, two_pi = math.pi, _TWO_PI
        sols: list[list[float]] = []
        for s1 in (1.0, -1.0):  # both shoulders: near r05 ≈ d4 they are close together
            q1 = phi1 + s1 * phi2 + pi / 2
            s_1, c_1 = math.sin(q1), math.cos(q1)
            c5 = (px * s_1 - py * c_1 - d4) / d6
            if abs(c5) > 1.0 + 1e-9:
                continue
            c5 = max(-1.0, min(1.0, c5))
            acos5 = math.acos(c5)
            s5s: tuple[float, ...] = (1.0, -1.0)
            if prefer is not None and acos5 > SINGULAR_BRANCH_RAD:
                p4 = prefer[4]
                s5s = (1.0,) if _wrapdist(acos5, p4) <= _wrapdist(-acos5, p4) else (-1.0,)
            inv01 = _inv12(dh12(0, q1))
            for s5 in s5s:
                q5 = s5 * acos5
                sin5 = math.sin(q5)
                if abs(sin5) < 1e-9:
                    q6 = q6_default
                else:  # t60 = inv(t): its rotation is t's transposed
                    q6 = math.atan2((-r01 * s_1 + r11 * c_1) / sin5, (r00 * s_1 - r10 * c_1) / sin5)
                t14 = _mul12(_mul12(inv01, t), _inv12(_mul12(dh12(4, q5), dh12(5, q6))))
                # p13 = t14 · (0, −d4, 0, 1) − (0, 0, 0, 1)
                p13x = -d4 * t14[1] + t14[3]
                p13y = -d4 * t14[5] + t14[7]
                p13z = -d4 * t14[9] + t14[11]
                n13 = math.sqrt(p13x * p13x + p13y * p13y + p13z * p13z)
                c3 = (n13**2 - a2**2 - a3**2) / (2 * a2 * a3)
                if abs(c3) > 1.0 + 1e-9:
                    continue
                c3 = max(-1.0, min(1.0, c3))
                acos3 = math.acos(c3)
                s3s: tuple[float, ...] = (1.0, -1.0)
                if prefer is not None and acos3 > SINGULAR_BRANCH_RAD:
                    p2 = prefer[2]
                    s3s = (1.0,) if _wrapdist(acos3, p2) <= _wrapdist(-acos3, p2) else (-1.0,)
                for s3 in s3s:
                    q3 = s3 * acos3
                    q2 = -math.atan2(p13y, -p13x) + math.asin(
                        max(-1.0, min(1.0, a3 * math.sin(q3) / n13))
                    )
                    # t34 = inv(t23)·t14, q4 from its first column; joints 2 and 3 turn about
                    # parallel axes (α = 0), so t23's rotation is Rz(q2 + q3)
                    c23, s23 = math.cos(q2 + q3), math.sin(q2 + q3)
                    q4 = math.atan2(-s23 * t14[0] + c23 * t14[4], c23 * t14[0] + s23 * t14[4])
                    sols.append([(x + pi) % two_pi - pi for x in (q1, q2, q3, q4, q5, q6)])
        return sols

    def inverse_all(
        self,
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
        t = _to12(np.asarray(t06, float))
        pref = None if prefer is None else np.asarray(prefer, float).tolist()
        return [
            np.array(q)
            for q in self._solutions(t, q6_default, pref)
            if not verify or _close12(self._forward12(q), t)
        ]

    def inverse(self, t06: ArrayLike, qnear: Sequence[float] | ArrayLike) -> Array:
        """The joint solution for ``t06`` nearest ``qnear`` (each joint unwrapped by 2π towards
        it); ``IKError`` when the pose is out of reach."""
        qn = np.asarray(qnear, float).tolist()
        t = _to12(np.asarray(t06, float))
        near = [_near(q, qn) for q in self._solutions(t, qn[5], qn)]
        near.sort(key=lambda q: _dev(q, qn))
        for q in near:
            if _dev(q, qn) < FAST_BRANCH_MAX_RAD and _close12(self._forward12_memo(q), t):
                return np.array(q)
        ranked = [(_dev(q, qn), q) for q in (_near(q, qn) for q in self._solutions(t, qn[5], None))]
        ranked.sort(key=lambda x: x[0])
        for _, q in ranked:
            if _close12(self._forward12(q), t):
                return np.array(q)
        raise IKError("no inverse kinematics solution: the pose is out of reach")


@functools.cache
def for_model(name: str) -> Kinematics:
    """The kinematics of model ``name`` (``UR10e``, …; ``KeyError`` for an unknown one)."""
    return Kinematics(get_model(name))


def rotvec_list(r: list[list[float]]) -> list[float]:
    """Rotation matrix (nested lists) → axis-angle vector (norm ≤ π), on floats.

    The angle is ``atan2(sin θ, cos θ)`` from the skew and the trace, accurate to rounding over
    the whole range (``acos`` of the trace alone loses half the digits near 0 and π: at
    π − 2e-6 it was off by 1e-4 rad).
    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r
    vx, vy, vz = r21 - r12, r02 - r20, r10 - r01
    sn2 = math.sqrt(vx * vx + vy * vy + vz * vz)  # 2 sin θ
    angle = math.atan2(0.5 * sn2, (r00 + r11 + r22 - 1.0) * 0.5)
    if angle < 1e-9:
        return [vx * 0.5, vy * 0.5, vz * 0.5]
    if math.pi - angle > 1e-6:
        k = angle / sn2
        return [vx * k, vy * k, vz * k]
    # near π: the axis from the symmetric part, sign from the largest diagonal element
    m = np.array(r)
    b = (m + m.T) * 0.5 - np.eye(3) * math.cos(angle)
    i = int(np.argmax(np.diag(b)))
    axis = b[:, i] / math.sqrt(max(b[i, i], 1e-18))
    if axis @ np.array([vx, vy, vz]) < 0:
        axis = -axis
    return (axis / np.linalg.norm(axis) * angle).tolist()


def rotvec(r: Array) -> Array:
    """Rotation matrix → axis-angle vector (norm ≤ π); cheap enough for every cycle."""
    return np.array(rotvec_list(np.asarray(r, float)[:3, :3].tolist()))


def matrix_to_pose(t: Array) -> Array:
    """4×4 → UR pose ``[x, y, z, rx, ry, rz]``."""
    a, b, c = np.asarray(t, float)[:3].tolist()
    return np.array([a[3], b[3], c[3], *rotvec_list([a[:3], b[:3], c[:3]])])
