"""The command mailbox shared with ``control.script``: registers, codes, sequence numbers.

PC → robot: one input recipe ``command`` (sequence number, code, nine doubles) sent as a
single data package, so the program sees a whole command in one controller cycle; and one
recipe ``heartbeat`` (a counter the PC changes every ``HEARTBEAT`` period, fed to the program's
watchdog). Robot → PC: the accepted and finished sequence numbers, the result code, an alive
counter, the watchdog trip count, the session token and the running motion's code.
"""

from __future__ import annotations

import enum
from collections.abc import Iterable
from dataclasses import dataclass

from sdi_hw.drivers.ur.rtde.variables import double_in, int_in, int_out

IN_SEQ = 24
IN_CODE = 25
IN_HEARTBEAT = 26
IN_ARGS = 24  # input_double_register_24 …
N_ARGS = 9

OUT_ACK = 24
OUT_DONE = 25
OUT_RESULT = 26
OUT_ALIVE = 27
OUT_TRIPS = 28
OUT_SESSION = 29
OUT_ACTIVE = 30
OUT_FORCE = 31

COMMAND_INPUTS: tuple[str, ...] = (
    int_in(IN_SEQ),
    int_in(IN_CODE),
    *(double_in(IN_ARGS + i) for i in range(N_ARGS)),
)
HEARTBEAT_INPUTS: tuple[str, ...] = (int_in(IN_HEARTBEAT),)
MAILBOX_OUTPUTS: tuple[str, ...] = tuple(
    int_out(n)
    for n in (
        OUT_ACK,
        OUT_DONE,
        OUT_RESULT,
        OUT_ALIVE,
        OUT_TRIPS,
        OUT_SESSION,
        OUT_ACTIVE,
        OUT_FORCE,
    )
)
ACK, DONE, RESULT, ALIVE, TRIPS, SESSION, ACTIVE, FORCE = MAILBOX_OUTPUTS
INT32_MAX = 2**31 - 1


class Code(enum.IntEnum):
    """Command codes (``input_int_register_25``)."""

    IDLE = 0
    MOVEL = 1
    MOVEJ = 2
    SPEEDL = 3
    SERVO = 4
    STOPL = 5
    STOPJ = 6
    SET_TCP = 7
    SET_PAYLOAD = 8
    FORCE_SETUP = 9
    FORCE_MODE = 10
    END_FORCE_MODE = 11
    FORCE_FRAME = 12


class Result(enum.IntEnum):
    """Result of a finished command (``output_int_register_26``)."""

    OK = 0
    PREEMPTED = 1  # never written by the script: a later command replaced it
    WATCHDOG = 2
    UNKNOWN_CODE = 3
    REFUSED_TRIPPED = 4


@dataclass(frozen=True, slots=True)
class Command:
    """One mailbox command: code + up to nine doubles (positions fixed by ``control.script``)."""

    code: Code
    args: tuple[float, ...] = ()

    def values(self, seq: int) -> list[int | float]:
        if len(self.args) > N_ARGS:
            raise ValueError(f"a command has at most {N_ARGS} arguments")
        padded = list(self.args) + [0.0] * (N_ARGS - len(self.args))
        return [seq, int(self.code), *map(float, padded)]


def _six(v: Iterable[float]) -> tuple[float, ...]:
    t = tuple(float(x) for x in v)
    if len(t) != 6:
        raise ValueError(f"six numbers expected, got {len(t)}")
    return t


def movel(pose: Iterable[float], accel_m_s2: float, speed_m_s: float) -> Command:
    return Command(Code.MOVEL, (*_six(pose), accel_m_s2, speed_m_s))


def movej(joints: Iterable[float], accel_rad_s2: float, speed_rad_s: float) -> Command:
    return Command(Code.MOVEJ, (*_six(joints), accel_rad_s2, speed_rad_s))


def speedl(twist: Iterable[float], accel_m_s2: float, time_s: float) -> Command:
    return Command(Code.SPEEDL, (*_six(twist), accel_m_s2, time_s))


def servo(pose: Iterable[float], time_s: float, lookahead_s: float, gain: float) -> Command:
    return Command(Code.SERVO, (*_six(pose), time_s, lookahead_s, gain))


def stopl(decel_m_s2: float) -> Command:
    return Command(Code.STOPL, (0.0,) * 6 + (decel_m_s2,))


def stopj(decel_rad_s2: float) -> Command:
    return Command(Code.STOPJ, (0.0,) * 6 + (decel_rad_s2,))


def set_tcp(pose: Iterable[float]) -> Command:
    return Command(Code.SET_TCP, _six(pose))


def set_payload(mass_kg: float, cog_m: Iterable[float]) -> Command:
    cog = tuple(float(x) for x in cog_m)
    if len(cog) != 3:
        raise ValueError("the centre of gravity has three coordinates")
    return Command(Code.SET_PAYLOAD, (mass_kg, *cog))


def force_setup(limits: Iterable[float], damping: float, gain_scaling: float) -> Command:
    """Force mode's speed limits (m/s, rad/s per task-frame axis), damping, gain scaling."""
    return Command(Code.FORCE_SETUP, (*_six(limits), damping, gain_scaling))


class TaskFrame(enum.IntEnum):
    """Force mode's task frame (the ``force mode`` command's d7)."""

    BASE = 0
    #: The TCP's frame when force mode starts.
    TOOL = 1
    #: The pose the last ``force frame`` command set.
    SET = 2


def force_mode(
    wrench: Iterable[float], selection_mask: int, frame: TaskFrame, time_s: float
) -> Command:
    """Comply along the axes of ``selection_mask`` (bit i = axis i) to apply ``wrench``, in
    the task frame ``frame``, for at most ``time_s``."""
    return Command(Code.FORCE_MODE, (*_six(wrench), float(selection_mask), float(frame), time_s))


def force_frame(pose: Iterable[float]) -> Command:
    """The task frame (a pose in the base frame) of the next force mode with ``TaskFrame.SET``."""
    return Command(Code.FORCE_FRAME, _six(pose))


def end_force_mode() -> Command:
    return Command(Code.END_FORCE_MODE)


def idle() -> Command:
    return Command(Code.IDLE)


class Sequencer:
    """Sequence numbers 1, 2, … (wrapping before INT32_MAX, never 0 = the start value)."""

    def __init__(self, start: int = 0) -> None:
        self.last = start

    def next(self) -> int:
        self.last = 1 if self.last >= INT32_MAX - 1 else self.last + 1
        return self.last
