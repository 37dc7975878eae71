"""URScript built-ins that ask the controller about its state: targets, history, payload,
safety limits, joint torques, tool contact; and ``set_gravity``."""

from __future__ import annotations

from typing import Any

import numpy as np

from sdi_hw.fakes.ur.errors import IKError
from sdi_hw.fakes.ur.motion import JointMove, LinearMove
from sdi_hw.fakes.ur.ports import ScriptHost
from sdi_hw.fakes.ur.urscript.args import to_pose, vec3, vec6
from sdi_hw.fakes.ur.urscript.errors import ScriptRuntimeError
from sdi_hw.fakes.ur.urscript.interpreter import Builtin
from sdi_hw.fakes.ur.urscript.values import Pose
from sdi_hw.geometry import matrix_to_pose, pose_to_matrix

#: tool_contact: the force (N) against the direction of travel that counts as a contact.
CONTACT_FORCE_N = 10.0
#: The joint step of the numerical Jacobian of get_joint_torques (rad).
JACOBIAN_STEP_RAD = 1e-6


def query_builtins(c: ScriptHost) -> dict[str, Builtin]:
    """The table's entries for controller ``c``."""
    kin = c.kinematics

    def history(steps: Any = 0) -> list[float]:
        n = int(steps)
        if n == 0 and not len(c.log.cycles):
            return [float(x) for x in c.q]
        try:
            return c.log.cycles.q_back(n)
        except IndexError:
            raise ScriptRuntimeError(
                f"get_actual_joint_positions_history: {n} steps back (kept: {len(c.log.cycles)})"
            ) from None

    def target_waypoint() -> Pose:
        m = c.motion
        if isinstance(m, LinearMove):
            return to_pose(matrix_to_pose(m.t1 @ c.tcp_matrix))
        if isinstance(m, JointMove):
            return to_pose(matrix_to_pose(kin.forward(m.q1) @ c.tcp_matrix))
        return to_pose(c.tcp_pose)

    def within_limits(x: Any) -> bool:
        v = vec6(x, "pose or joint positions")
        if isinstance(x, Pose):
            try:
                q = kin.inverse(pose_to_matrix(v) @ np.linalg.inv(c.tcp_matrix), c.q)
            except IKError:
                return False
        else:
            q = v
        return bool(np.all(q >= kin.Q_MIN) and np.all(q <= kin.Q_MAX))

    def joint_torques() -> list[float]:
        # τ = Jᵀ·F: the joint torques that hold the external wrench at the TCP (base frame)
        q0 = np.asarray(c.q, float)
        p0 = matrix_to_pose(kin.forward(q0) @ c.tcp_matrix)
        jac = np.zeros((6, 6))
        for i in range(6):
            dq = q0.copy()
            dq[i] += JACOBIAN_STEP_RAD
            jac[:, i] = (matrix_to_pose(kin.forward(dq) @ c.tcp_matrix) - p0) / JACOBIAN_STEP_RAD
        return [float(x) for x in -(jac.T @ np.asarray(c.tcp_force, float))]

    def tool_contact(direction: Any = None) -> int:
        d = np.asarray(c.tcp_twist if direction is None else vec6(direction, "direction"))
        lin = d[:3]
        norm = float(np.linalg.norm(lin))
        if norm == 0:
            return 0
        against = -float(np.asarray(c.tcp_force[:3]) @ lin) / norm
        return 1 if against > CONTACT_FORCE_N else 0

    def set_gravity(d: Any) -> None:
        c.gravity = vec3(d, "gravity direction")

    return {
        "get_target_tcp_speed": Builtin(lambda: [float(x) for x in c.tcp_twist]),
        "get_target_payload": Builtin(lambda: float(c.payload_kg)),
        "get_target_payload_cog": Builtin(lambda: list(c.payload_cog)),
        "get_target_payload_inertia": Builtin(lambda: list(c.payload_inertia)),
        "get_actual_joint_positions_history": Builtin(history),
        "get_target_waypoint": Builtin(target_waypoint),
        "is_within_safety_limits": Builtin(within_limits),
        "get_joint_torques": Builtin(joint_torques),
        "get_actual_tool_flange_pose": Builtin(lambda: to_pose(matrix_to_pose(c.flange_matrix))),
        "tool_contact": Builtin(tool_contact),
        "set_gravity": Builtin(set_gravity),
    }
