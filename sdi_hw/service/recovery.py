"""The arm before a run and after a stop: free to move, or recovered through the dashboard.

``ready_arm`` refuses a ``start`` or ``retry`` while a safety stop holds the arm (saying what
to do) and restarts the control program when it is merely not running (after a controller
restart, or a stop cleared on the pendant: nothing moves by that); ``refuse_away_from_home``
refuses a ``start`` with the arm away from ``[poses].home``. ``recover_arm`` is
``sdi recover``: refused while e-stopped; after a protective stop it unlocks through the
dashboard and restarts the control program (``Arm.recover``), then sets the tool again and
checks that the arm is idle (a mailbox round trip, at rest).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from sdi_hw.config.commissioning import TaughtPose
from sdi_hw.drivers.ur.arm import Arm
from sdi_hw.drivers.ur.errors import ProgramStopped, URError
from sdi_hw.executive.cell import set_tool
from sdi_hw.executive.errors import NotAtHome
from sdi_hw.executive.start_pose import check_at_home
from sdi_hw.service.errors import Refused, ServiceError

#: At rest means slower than this (m/s).
AT_REST_M_S = 0.002

ESTOP_HELP = (
    "the arm is emergency-stopped; release the e-stop and power the arm on at the pendant, "
    "then `sdi recover`"
)
PSTOP_HELP = "a protective stop holds the arm; clear it on the pendant, then `sdi recover`"


def _fault(arm: Arm) -> URError | None:
    s = arm.rtde.latest
    return None if s is None else arm.safety.fault(s, arm.session)


async def restart_program(arm: Arm) -> None:
    """Upload the control program again and set the tool (nothing moves)."""
    await arm.upload_program()
    await set_tool(arm)


async def ready_arm(arm: Arm, op: str) -> None:
    """The arm free to move for ``op`` (``start``, ``retry``), or ``Refused`` saying why."""
    if arm.emergency_stopped.is_set():
        raise Refused(f"{op} refused: {ESTOP_HELP}")
    if arm.protective_stopped.is_set():
        raise Refused(f"{op} refused: {PSTOP_HELP}")
    fault = _fault(arm)
    if isinstance(fault, ProgramStopped):
        try:
            await restart_program(arm)
        except URError as exc:
            raise Refused(
                f"{op} refused: the arm's control program is not running and would not start "
                f"({exc}); is the arm in Remote Control mode? Then `sdi recover`"
            ) from None
    elif fault is not None:
        raise Refused(f"{op} refused: {fault}; clear it on the pendant, then `sdi recover`")


def refuse_away_from_home(
    arm: Arm, tcp_in_flange: Sequence[float], poses: Mapping[str, TaughtPose]
) -> None:
    """A ``start`` from ``[poses].home`` only (``executive.start_pose``), or ``Refused``."""
    try:
        check_at_home(arm.tcp_pose(), tcp_in_flange, poses)
    except NotAtHome as exc:
        raise Refused(f"start refused: {exc}") from None


async def recover_arm(arm: Arm) -> None:
    """``sdi recover``: unlock a protective stop, restart the program, check the arm idle."""
    if arm.emergency_stopped.is_set():
        raise Refused(f"recover refused: {ESTOP_HELP} again")
    protective = arm.protective_stopped.is_set()
    if not protective and _fault(arm) is None:
        raise Refused(
            "recover refused: the arm is not protective-stopped and its control program runs; "
            "nothing to do"
        )
    try:
        if protective:
            await arm.recover()  # the unlock delay, the popup, unlock, the program again
            await set_tool(arm)
        else:
            await restart_program(arm)
        await arm.idle()
    except URError as exc:
        raise ServiceError(f"the arm did not recover: {exc}") from None
    fault = _fault(arm)
    speed = math.sqrt(sum(v * v for v in arm.tcp_speed()[:3]))
    if fault is not None or speed > AT_REST_M_S:
        why = fault or f"moving at {speed * 1e3:.1f} mm/s"
        raise ServiceError(f"the arm is not idle after the recovery: {why}")
