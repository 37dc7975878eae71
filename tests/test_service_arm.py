"""The service's side of the arm, against the fake controller in this process: the idle state
rate (``RTDEClient.set_frequency``: 10 Hz between runs, kept over a reconnect, the full rate
back before a move), the checks before a run (``ready_arm``: refusals that say what to do, a
stopped control program restarted; a start away from ``[poses].home``) and ``sdi recover``
(``recover_arm``)."""

from __future__ import annotations

import asyncio
import time

import pytest
import test_ur_arm_fake as fake_ur

from sdi_hw.config.commissioning import TaughtPose
from sdi_hw.drivers.ur.arm import Arm
from sdi_hw.fakes.ur.controller import FakeURController
from sdi_hw.service.errors import Refused
from sdi_hw.service.recovery import (
    ESTOP_HELP,
    PSTOP_HELP,
    ready_arm,
    recover_arm,
    refuse_away_from_home,
)

WAIT = fake_ur.WAIT
#: The fake controller and an arm connected to it: test_ur_arm_fake's fixtures.
ctrl = fake_ur.ctrl
arm = fake_ur.arm


async def _rate_hz(connected: Arm, seconds: float = 1.0) -> float:
    n0 = connected.rtde.stats.packages
    await asyncio.sleep(seconds)
    return (connected.rtde.stats.packages - n0) / seconds


async def test_the_state_rate_goes_down_between_runs_and_back_before_a_move(
    ctrl: FakeURController, arm: Arm
) -> None:
    await arm.rtde.set_frequency(10.0)
    assert arm.rtde.frequency_hz == 10.0
    assert 5.0 <= await _rate_hz(arm) <= 15.0
    missed = arm.rtde.stats.missed_cycles
    # A reconnect keeps the rate asked for.
    arm.rtde.handshaken.clear()
    ctrl.faults.drop("rtde")
    async with asyncio.timeout(WAIT):
        await arm.rtde.handshaken.wait()
    assert arm.rtde.frequency_hz == 10.0
    await arm.rtde.set_frequency(500.0)
    assert await _rate_hz(arm, 0.5) > 100.0
    assert arm.rtde.stats.missed_cycles - missed < 50  # the pauses are no gaps
    await arm.idle()
    target = arm.tcp_pose()
    target[2] -= 0.01
    await arm.move_l(target, speed_m_s=0.1, timeout_s=WAIT)


async def test_ready_arm_refuses_a_stop_and_restarts_a_stopped_program(
    ctrl: FakeURController, arm: Arm
) -> None:
    await ready_arm(arm, "start")  # free: nothing to do
    with pytest.raises(Refused, match="recover refused: the arm is not protective-stopped"):
        await recover_arm(arm)
    await arm.dashboard.stop()  # the program stops (a controller restart, a pendant's stop)
    await arm.rtde.wait_for(lambda s: s.integer("runtime_state") != 2, WAIT)
    await ready_arm(arm, "start")
    assert arm.runtime_state() == "PLAYING"
    await arm.idle()


async def test_recover_after_a_protective_stop_and_refused_while_estopped(
    ctrl: FakeURController, arm: Arm
) -> None:
    ctrl.faults.protective_stop()
    async with asyncio.timeout(WAIT):
        await arm.protective_stopped.wait()
    with pytest.raises(Refused) as refused:
        await ready_arm(arm, "retry")
    assert str(refused.value) == f"retry refused: {PSTOP_HELP}"
    t0 = time.monotonic()
    await recover_arm(arm)
    assert time.monotonic() - t0 < WAIT
    assert arm.safety_mode() == "NORMAL" and arm.runtime_state() == "PLAYING"
    await ready_arm(arm, "retry")
    ctrl.faults.estop()
    async with asyncio.timeout(WAIT):
        await arm.emergency_stopped.wait()
    with pytest.raises(Refused, match="recover refused: the arm is emergency-stopped"):
        await recover_arm(arm)
    with pytest.raises(Refused) as refused:
        await ready_arm(arm, "start")
    assert str(refused.value) == f"start refused: {ESTOP_HELP}"


async def test_a_start_away_from_home_is_refused_saying_how_far(
    ctrl: FakeURController, arm: Arm
) -> None:
    tcp = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # the fixture's arm: no TCP offset set
    here = [float(v) for v in arm.tcp_pose()]
    poses = {"home": TaughtPose(tcp_pose=tuple(here), tcp_offset=tcp)}  # type: ignore[arg-type]
    refuse_away_from_home(arm, tcp, poses)  # at home: nothing
    refuse_away_from_home(arm, tcp, {})  # no home taught: not checked
    away = list(here)
    away[2] += 0.05
    await arm.move_l(away, speed_m_s=0.2, accel_m_s2=1.0)
    with pytest.raises(Refused, match=r"start refused: the arm is 50 mm and 0 deg from \[poses"):
        refuse_away_from_home(arm, tcp, poses)
