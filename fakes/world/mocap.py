"""How the physical flange's set-point (the mocap body) follows the commanded flange pose: no
faster than the arm can move.

``MOCAP_MAX_SPEED_M_S`` and ``MOCAP_MAX_RATE_RAD_S`` are per unit of *world* time: the UR10's
top TCP speed (1 m/s) and its fastest joints' top rate (the wrist's 180 deg/s). A real arm runs
its 500 Hz control loop on its own CPU and never jumps; here the controller fake and the world
share a busy host's CPU, and after a host stall the command has moved on (the controller fake
catches up its clock, the world re-anchors its deadlines) while the physics has not: applied in
one step, a 45 deg/s tilt stalled for 0.2 s put the set-point 9 deg away at once, the soft weld
yanked the tool after it and the wrist read 50-130 N (protective stops in unwatched moves).
Rate-limited (the TCP and the rotation by the same fraction, like a linear move), the tool
catches up along a path the arm could have moved; every move within these limits is applied
unchanged. Measured (expedited card, direct drive, the command jumping 70.3 -> 61.5 deg in one
step): peak wrist force 121 N unlimited, 44 N rate-limited (5 N when tilting without a stall).
"""

from __future__ import annotations

import mujoco
import numpy as np

from sdi_hw.fakes.world.base import Array

MOCAP_MAX_SPEED_M_S = 1.0
MOCAP_MAX_RATE_RAD_S = np.pi


def toward(current: Array, target: Array, max_m: float, max_rad: float, t_tcp: Array) -> Array:
    """The flange pose ``current`` moved toward ``target`` by at most ``max_m`` (the TCP's
    travel, ``t_tcp`` = TCP in flange) and ``max_rad``, both by the same fraction of the way: the
    TCP straight, the rotation about the fixed axis of the remaining turn (as a linear move)."""
    a, b = current @ t_tcp, target @ t_tcp
    dp = b[:3, 3] - a[:3, 3]
    dist = float(np.linalg.norm(dp))
    r_err = b[:3, :3] @ a[:3, :3].T
    angle = float(np.arccos(np.clip((np.trace(r_err) - 1.0) / 2.0, -1.0, 1.0)))
    frac = min(1.0, max_m / max(dist, 1e-12), max_rad / max(angle, 1e-12))
    if frac >= 1.0:
        return target.copy()
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r_err).reshape(9))
    axis = q[1:] / max(float(np.linalg.norm(q[1:])), 1e-12)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    turn = frac * angle
    out = np.eye(4)
    out[:3, :3] = (np.eye(3) + np.sin(turn) * k + (1 - np.cos(turn)) * (k @ k)) @ a[:3, :3]
    out[:3, 3] = a[:3, 3] + frac * dp
    return out @ np.linalg.inv(t_tcp)


def mat_quat(r: Array) -> Array:
    """MuJoCo's quaternion (w, x, y, z) of a rotation matrix."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r).reshape(9))
    return q
