"""Servo streaming: one ``servo`` mailbox command per RTDE state, from a path given whole
(``Arm.servo_path``) or decided pose by pose as it goes (``Arm.servo_follow``)."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from sdi_hw.drivers.ur import mailbox as mb
from sdi_hw.drivers.ur.errors import CommandTimeout, IllegalRequest, URError
from sdi_hw.drivers.ur.limits import MotionLimits, Vector
from sdi_hw.drivers.ur.program_client import ACK_TIMEOUT_S
from sdi_hw.drivers.ur.state import ArmState


class ServoArm(Protocol):
    """What a stream needs of ``Arm`` (its links, its config, its stops)."""

    rtde: Any
    program: Any
    config: Any

    def stop_now(self, decel_m_s2: float | None = None) -> int: ...

    async def stop(self, decel_m_s2: float | None = None) -> ArmState: ...


NextPose = Callable[[], "np.ndarray | None"]


def checked(
    limits: MotionLimits,
    next_pose: Callable[[], Vector | None],
    start: np.ndarray,
    period_s: float,
) -> NextPose:
    """``next_pose`` with each pose checked as ``servo_path`` checks a path (finite, in the
    workspace, within the TCP speed limit of the one before; ``IllegalRequest``)."""
    prev = start

    def one() -> np.ndarray | None:
        nonlocal prev
        pose = next_pose()
        if pose is None:
            return None
        p = limits.servo_poses([pose])
        limits.servo_steps(p, prev, period_s)
        prev = p[0]
        return p[0]

    return one


async def stream(
    arm: ServoArm,
    next_pose: NextPose,
    limit_s: float,
    what: str,
    lookahead_s: float | None,
    gain: float | None,
    decel_m_s2: float | None,
) -> ArmState:
    """Send ``next_pose()`` on each RTDE state until it gives None, then stop the arm; a pose
    refused or ``limit_s`` run out stops it at once (``stop_now``) and raises."""
    dt = 1.0 / arm.rtde.frequency_hz
    look = arm.config.servo_lookahead_s if lookahead_s is None else lookahead_s
    g = arm.config.servo_gain if gain is None else gain
    await arm.program.ready()
    seq = 0
    i = 0
    t0 = time.monotonic()
    try:
        async with asyncio.timeout(limit_s):
            # depth 1: after a hiccup, answer only the newest state (the path slows down
            # rather than skipping points, which would exceed the speed limit)
            async for s in arm.rtde.states(depth=1):
                fault = arm.program.safety.fault(s, arm.program.session)
                if fault is not None:
                    raise await arm.program.safety.explained(fault)
                pose = next_pose()
                if pose is None:
                    break
                seq = arm.program.send(mb.servo(pose, dt, look, g))
                i += 1
    except TimeoutError as exc:
        if isinstance(exc, URError):
            raise
        arm.stop_now(decel_m_s2)
        raise CommandTimeout(
            f"servo path {what}: {i} poses sent in {time.monotonic() - t0:.2f} s "
            f"(limit {limit_s:.2f} s)"
        ) from None
    except IllegalRequest:
        arm.stop_now(decel_m_s2)
        raise
    if i:  # (a follower may give no pose at all)
        await arm.program.wait_seq(seq, ACK_TIMEOUT_S, done=True)
    return await arm.stop(decel_m_s2)
