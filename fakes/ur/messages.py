"""What primary and secondary (30001/30002) send unasked: VERSION on connect, ROBOT_STATE.

:class:`StateMessages` is the ports' :class:`~sdi_hw.fakes.ur.ports.MessageSource`: it maps
the controller's state onto :mod:`~sdi_hw.fakes.ur.primary_codec` messages (10 Hz, off the
control cycle). Every ROBOT_STATE also carries the arm's KINEMATICS_INFO and
CONFIGURATION_DATA (:mod:`~sdi_hw.fakes.ur.robot_config`).
"""

from __future__ import annotations

from sdi_hw.fakes.ur import primary_codec as pc
from sdi_hw.fakes.ur.models import RobotModel
from sdi_hw.fakes.ur.modes import EMERGENCY_STOPPED, POWERED, RuntimeState, SafetyMode
from sdi_hw.fakes.ur.ports import ModeState, ProgramState, RobotState
from sdi_hw.fakes.ur.robot_config import arm_subpackages
from sdi_hw.fakes.ur.versions import Version


def ts_us(timestamp_s: float) -> int:
    """Controller time as robot messages carry it (µs)."""
    return int(timestamp_s * 1e6)


class StateMessages:
    """VERSION and ROBOT_STATE messages of one controller."""

    def __init__(
        self,
        c: RobotState,
        modes: ModeState,
        programs: ProgramState,
        version: Version,
        build_date: str,
        model: RobotModel,
    ) -> None:
        self.c = c
        self.modes = modes
        self.programs = programs
        self.version = version
        self.build_date = build_date
        self.arm = arm_subpackages(model)  # the same in every message

    def version_message(self) -> bytes:
        return pc.version_message(ts_us(self.c.timestamp), self.version, self.build_date)

    def robot_state_message(self) -> bytes:
        c, modes = self.c, self.modes
        runtime_state = self.programs.runtime_state
        state = pc.robot_state(
            ts_us(c.timestamp),
            power_on=modes.robot_mode in POWERED,
            estopped=modes.safety_mode in EMERGENCY_STOPPED,
            pstopped=modes.safety_mode == SafetyMode.PROTECTIVE_STOP,
            running=runtime_state == RuntimeState.PLAYING,
            paused=runtime_state == RuntimeState.PAUSED,
            robot_mode=modes.robot_mode,
            speed_fraction=c.speed_fraction,
            q=c.q,
            qd=c.qd,
            tcp_pose=c.tcp_pose,
            tcp_offset=c.tcp_offset,
        )
        # the state's own sub-packages, then the arm's: one ROBOT_STATE message
        return pc.frame(pc.ROBOT_STATE, state[5:] + self.arm)
