"""ur_rtde's RTDEControlInterface through its calls, run as a child process (argv: host, what).

``what`` = ``all`` (every call of issue 17's list) or ``short`` (connect, moveL, moveJ, IK,
isProgramRunning, disconnect). Prints one JSON object: what each call returned and the
poses reached; the test judges them. Imports only ur_rtde and the standard library.
"""

from __future__ import annotations

import json
import sys
import time

import rtde_control
import rtde_receive

#: ur_rtde's servo stream: 500 Hz for this long (issue 17).
SERVO_S = 10.0
SERVO_DT = 0.002
#: The longest wait for force mode to move the arm 2 mm.
FORCE_WAIT_S = 20.0


def main(host: str, what: str) -> dict:
    c = rtde_control.RTDEControlInterface(host)
    r = rtde_receive.RTDEReceiveInterface(host)
    out: dict = {"connected": c.isConnected(), "running": c.isProgramRunning()}
    start = r.getActualTCPPose()
    out["start_pose"] = start
    target = list(start)
    target[0] += 0.03
    target[2] -= 0.02
    out["movel_ok"] = c.moveL(target, 0.1, 0.5)
    out["movel_target"] = target
    out["movel_reached"] = r.getActualTCPPose()
    q_goal = list(r.getActualQ())
    q_goal[0] += 0.1
    q_goal[5] -= 0.2
    out["movej_ok"] = c.moveJ(q_goal, 0.5, 1.0)
    out["movej_target"] = q_goal
    out["movej_reached"] = r.getActualQ()
    pose = r.getActualTCPPose()
    out["ik_pose"] = pose
    out["ik_q"] = c.getInverseKinematics(pose)
    if what == "all":
        out["speedl_ok"] = c.speedL([0.0, 0.0, 0.02, 0.0, 0.0, 0.0], 0.25, 0.0)
        time.sleep(0.5)
        out["speedl_speed"] = r.getActualTCPSpeed()
        out["speedstop_ok"] = c.speedStop(1.0)
        # speedStop returns on its program's answer, not at rest (20 ms of deceleration from
        # 0.02 m/s at 1 m/s², and the receive stream a cycle or two behind): the speed read
        # once the stream shows rest, or after 0.5 s whatever it shows.
        end = time.monotonic() + 0.5
        while abs(r.getActualTCPSpeed()[2]) >= 1e-4 and time.monotonic() < end:
            time.sleep(0.002)
        out["after_speedstop_speed"] = r.getActualTCPSpeed()
        out["servo"] = _servo_stream(c, r)
        out["stopl_ok"] = c.stopL(1.0) is None
        out["steady_after_stopl"] = c.isSteady()
        out["zero_ok"] = c.zeroFtSensor()
        before = r.getActualTCPPose()
        out["forcemode_ok"] = c.forceMode(
            [0, 0, 0, 0, 0, 0],
            [0, 0, 1, 0, 0, 0],
            [0, 0, -10, 0, 0, 0],
            2,
            [0.1, 0.1, 0.05, 0.1, 0.1, 0.1],
        )
        # it gives way downwards: wait for 2 mm (a loaded machine runs fewer cycles a second)
        end = time.monotonic() + FORCE_WAIT_S
        while r.getActualTCPPose()[2] - before[2] > -0.002 and time.monotonic() < end:
            time.sleep(0.01)
        out["forcemode_moved_z"] = r.getActualTCPPose()[2] - before[2]
        out["forcemodestop_ok"] = c.forceModeStop()
    out["running_before_disconnect"] = c.isProgramRunning()
    c.stopScript()
    c.disconnect()
    out["connected_after"] = c.isConnected()
    r.disconnect()
    return out


def _servo_stream(
    c: rtde_control.RTDEControlInterface, r: rtde_receive.RTDEReceiveInterface
) -> dict:
    pose = r.getActualTCPPose()
    n = int(SERVO_S / SERVO_DT)
    sent = 0
    t0 = time.monotonic()
    for i in range(n):
        t_start = c.initPeriod()
        p = list(pose)
        p[1] += 0.02 * (i / n)  # 2 cm along y over the stream
        if c.servoL(p, 0.5, 0.5, SERVO_DT, 0.1, 300):
            sent += 1
        c.waitPeriod(t_start)
    wall = time.monotonic() - t0
    c.servoStop(1.0)
    final = list(pose)
    final[1] += 0.02 * ((n - 1) / n)
    return {"sent": sent, "of": n, "wall_s": wall, "target": final, "reached": r.getActualTCPPose()}


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1], sys.argv[2])), flush=True)
