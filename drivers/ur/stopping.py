"""A stop that reaches the arm when RTDE may not.

The stop goes out as a mailbox command on RTDE, as every command does. When that link is lost
(the write fails) or has gone quiet (the newest state older than ``QUIET_S``: a half-open or
stalled link may not carry the command either), the same stop is also sent as a program on
the secondary interface. That program replaces the control program, whose heartbeat watchdog
would otherwise be the arm's only stop, a whole ``watchdog_s`` later; a retry uploads the
control program again (``Arm.restart_program_if_stopped``).
"""

from __future__ import annotations

import contextlib

from sdi_hw.drivers.ur import mailbox as mb
from sdi_hw.drivers.ur.errors import LinkLost
from sdi_hw.drivers.ur.primary import PrimaryClient
from sdi_hw.drivers.ur.program_client import ProgramClient

#: RTDE states older than this when a stop is sent: the stop also goes over the secondary
#: interface (the health watcher's bound for an e-Series stream is 50 ms; a CB3's 100 ms).
QUIET_S = 0.1


def send_stop(program: ProgramClient, secondary: PrimaryClient, cmd: mb.Command, text: str) -> int:
    """Send ``cmd`` on RTDE now, and ``text`` (the stop as a program) on the secondary
    interface too when RTDE cannot be trusted to carry it; raises ``LinkLost`` when RTDE is
    down (after the secondary stop went out, if it could)."""
    try:
        seq = program.send(cmd)
    except LinkLost:
        _over_secondary(secondary, text)
        raise
    if program.rtde.age_s() > QUIET_S:
        _over_secondary(secondary, text)
    return seq


def _over_secondary(secondary: PrimaryClient, text: str) -> None:
    with contextlib.suppress(LinkLost):  # both links down: the program's watchdog stops it
        secondary.send_script(text)
