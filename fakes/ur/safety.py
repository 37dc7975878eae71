"""The safety state machine: robot and safety modes, their transitions, the wrist-force rule.

:class:`SafetyState` holds ``robot_mode``, ``safety_mode`` and the time of the last protective
stop, and makes every transition (stops, e-stop, power, brakes, unlock, restart) with the
arm's deceleration, the program's pause or stop and the robot messages each one sends. The
mode numbers are :mod:`sdi_hw.fakes.ur.modes`'.
"""

from __future__ import annotations

import time

import numpy as np

from sdi_hw.fakes.ur import primary_codec as pc
from sdi_hw.fakes.ur.modes import RobotMode, SafetyMode
from sdi_hw.fakes.ur.ports import SafetyHost

#: Deceleration of a protective stop (category 2) and of an e-stop (category 1), rad/s².
PSTOP_DECEL_RAD_S2 = 8.0
ESTOP_DECEL_RAD_S2 = 20.0
#: Deceleration when a program stops while the arm moves, rad/s².
PROGRAM_STOP_DECEL_RAD_S2 = 4.0
#: Protective-stop error code the controller reports (C153: "force limit" class of stops).
PSTOP_CODE = 153
#: The code in the SAFETY_MODE message of an emergency stop.
ESTOP_CODE = 187
#: ERROR_CODE of a script refused because the robot is not in Remote Control (C210).
SCRIPT_REFUSED_CODE = 210

G = 9.81


def tcp_force_base(
    wrench_sensor: np.ndarray, r_base_flange: np.ndarray, payload_kg: float
) -> np.ndarray:
    """The sensor wrench rotated into the base frame with the payload's weight removed."""
    f = r_base_flange @ wrench_sensor[:3]
    m = r_base_flange @ wrench_sensor[3:]
    f = f - np.array([0.0, 0.0, -payload_kg * G])
    return np.concatenate([f, m])


class SafetyState:
    """Robot mode, safety mode and their transitions, for one controller."""

    def __init__(self, host: SafetyHost, *, powered: bool, unlock_delay_s: float) -> None:
        self.host = host
        self.robot_mode = RobotMode.RUNNING if powered else RobotMode.POWER_OFF
        self.safety_mode = SafetyMode.NORMAL
        #: ``time.monotonic()`` of the last protective stop.
        self.pstop_time = 0.0
        #: The controller's "5 s after occurrence" rule for ``unlock protective stop``.
        self.unlock_delay_s = unlock_delay_s

    def can_run_program(self) -> bool:
        """Robot RUNNING and safety NORMAL: a program may start or resume."""
        return self.robot_mode == RobotMode.RUNNING and self.safety_mode == SafetyMode.NORMAL

    def protective_stop(self, reason: str) -> None:
        if self.safety_mode != SafetyMode.NORMAL:
            return
        h = self.host
        self.safety_mode = SafetyMode.PROTECTIVE_STOP
        self.pstop_time = time.monotonic()
        h.log.add("protective_stop", h.timestamp, reason=reason)
        h.begin_stop(PSTOP_DECEL_RAD_S2, False, "protective_stop")
        h.programs.pause_on_stop()
        ts = h.ts_us()
        h.broadcast(
            pc.error_code(ts, PSTOP_CODE, 0, pc.WARNING_LEVEL, f"Protective stop: {reason}")
        )
        h.broadcast(pc.safety_mode_message(ts, PSTOP_CODE, 0, SafetyMode.PROTECTIVE_STOP))

    def estop(self) -> None:
        h = self.host
        self.safety_mode = SafetyMode.ROBOT_EMERGENCY_STOP
        h.log.add("estop", h.timestamp)
        h.begin_stop(ESTOP_DECEL_RAD_S2, False, "estop")
        h.programs.end(decel=False)
        self.robot_mode = RobotMode.POWER_OFF
        h.broadcast(
            pc.safety_mode_message(h.ts_us(), ESTOP_CODE, 0, SafetyMode.ROBOT_EMERGENCY_STOP)
        )

    def release_estop(self) -> None:
        if self.safety_mode == SafetyMode.ROBOT_EMERGENCY_STOP:
            self.safety_mode = SafetyMode.NORMAL
            self.host.log.add("estop_released", self.host.timestamp)

    def unlock_protective_stop(self) -> None:
        if self.safety_mode == SafetyMode.PROTECTIVE_STOP:
            self.safety_mode = SafetyMode.NORMAL
            self.host.log.add("protective_stop_unlocked", self.host.timestamp)

    def restart_safety(self) -> None:
        self.safety_mode = SafetyMode.NORMAL
        self.robot_mode = RobotMode.POWER_OFF
        self.host.programs.end()

    def power_on(self) -> None:
        if self.robot_mode == RobotMode.POWER_OFF and self.safety_mode == SafetyMode.NORMAL:
            self.robot_mode = RobotMode.IDLE

    def power_off(self) -> None:
        self.host.programs.end()
        self.robot_mode = RobotMode.POWER_OFF

    def brake_release(self) -> None:
        if self.safety_mode != SafetyMode.NORMAL:
            return
        self.robot_mode = RobotMode.RUNNING
