"""2F driver against the 2F fake on a pseudo-terminal: activation, moves, faults, link loss."""

from __future__ import annotations

import asyncio
import logging
import time

import numpy as np
import pytest

from sdi_hw.config.robotiq import GripperLinkConfig
from sdi_hw.drivers.robotiq import errors as E
from sdi_hw.drivers.robotiq.gripper import Gripper
from sdi_hw.drivers.robotiq.gripper_codec import Activation, ObjectStatus, encode_command
from sdi_hw.fakes.robotiq.gripper_fake import FakeGripper
from sdi_hw.fakes.world.kinematic import KinematicWorld

#: Generous bound for waits on the fake (the other core may be busy).
WAIT_S = 5.0


@pytest.fixture(autouse=True)
def _quiet_pymodbus(caplog):
    caplog.set_level(logging.CRITICAL, logger="pymodbus")


async def wait_status(g: Gripper, pred, timeout_s: float = WAIT_S):
    """Poll until ``pred(status)``; a deadline, not asyncio.timeout (see Gripper._poll)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        st = await g.read_status()
        if pred(st):
            return st
        await asyncio.sleep(0.005)
    raise AssertionError(f"status condition not met in {timeout_s} s; last {st}")


def cfg(port: str, **kw) -> GripperLinkConfig:
    base = dict(
        port=port,
        timeout_s=0.1,
        retries=1,
        activation_timeout_s=3.0,
        move_timeout_s=4.0,
        reconnect_timeout_s=1.0,
    )
    return GripperLinkConfig(**(base | kw))


def part_between_fingers(world: KinematicWorld) -> None:
    """Put the fingertips at mid-height of the standing part (tool pointing down)."""
    p = world.p
    t = np.diag([1.0, -1.0, -1.0, 1.0])
    t[:3, 3] = (p.part_home[0], p.part_home[1], p.part_length_m / 2 + p.fingertip_in_flange[2])
    world.set_flange_pose(t)


@pytest.fixture
async def fake():
    async with FakeGripper(activation_s=0.2) as f:
        yield f


@pytest.fixture
async def gripper(fake):
    async with Gripper(cfg(fake.port)) as g:
        yield g


async def test_activation_runs_and_ends_open(fake, gripper):
    st = await gripper.read_status()
    assert st.gACT == 0 and st.gSTA == Activation.RESET
    await gripper.write_command(encode_command(act=True))
    assert (await gripper.read_status()).gSTA == Activation.IN_PROGRESS
    st = await gripper.activate()
    assert st.activated and st.gPO == fake.spec.open_count
    assert await gripper.width_mm() == pytest.approx(85.0)
    # Already active: activate() leaves it alone (no reset, no new activation run).
    again = await gripper.activate()
    assert again.activated and (await gripper.read_status()).gSTA == Activation.COMPLETE


async def test_activation_timeout(fake):
    fake.block_activation(fault=False, hang=True)
    async with Gripper(cfg(fake.port, activation_timeout_s=0.4)) as g:
        with pytest.raises(E.GripperActivationTimeout):
            await g.activate()


async def test_activation_fault_then_clear(fake, gripper):
    fake.block_activation(fault=True)
    with pytest.raises(E.GripperActivationFault):
        await gripper.activate()
    fake.block_activation(fault=False)
    st = await gripper.clear_fault()
    assert st.activated and st.gFLT == 0


async def test_moves_without_a_part(gripper):
    await gripper.activate()
    r = await gripper.move(40.0, speed_mm_s=150, force_n=100)
    assert r.outcome == "reached" and r.width_mm == pytest.approx(40.0, abs=0.5)
    r = await gripper.move(0.0)
    assert r.outcome == "reached" and r.width_mm == pytest.approx(0.0, abs=0.5)
    r = await gripper.move(85.0)
    assert r.outcome == "reached" and r.width_mm == pytest.approx(85.0, abs=0.5)
    assert not r.object_detected


async def test_move_with_a_part_detects_it_and_releases_it(fake, gripper):
    await gripper.activate()
    part_between_fingers(fake.world)
    r = await gripper.move(0.0, force_n=100)
    assert r.outcome == "object_closing" and r.object_detected
    assert r.width_mm == pytest.approx(fake.world.p.part_thickness_m * 1000, abs=0.6)
    assert r.current_ma > 0
    assert fake.world.snapshot().part_grasped
    # The same width again after a contact: the driver re-arms rGTO, the result is the same.
    r = await gripper.move(0.0, force_n=100)
    assert r.outcome == "object_closing"
    r = await gripper.move(85.0)
    assert r.outcome == "reached" and not fake.world.snapshot().part_grasped


async def test_object_while_opening(fake, gripper):
    await gripper.activate()
    await gripper.move(10.0)
    fake.model.inner_stop_mm = 60.0
    r = await gripper.move(85.0)
    assert r.outcome == "object_opening"
    assert r.width_mm == pytest.approx(60.0, abs=0.6)


async def test_part_slips_out(fake, gripper):
    await gripper.activate()
    part_between_fingers(fake.world)
    assert (await gripper.move(0.0)).outcome == "object_closing"
    fake.slip_part()
    st = await wait_status(gripper, lambda s: s.gOBJ == ObjectStatus.AT_POSITION)
    assert gripper.stroke.to_mm(st.gPO) < 1.0  # fingers closed on nothing


async def test_stop_during_a_move(fake, gripper):
    await gripper.activate()
    move = asyncio.create_task(gripper.move(0.0, speed_mm_s=20))
    await wait_status(gripper, lambda s: s.gPO >= 20)
    st = await gripper.stop()
    assert st.gGTO == 0
    r = await move
    assert r.outcome == "stopped" and 5.0 < r.width_mm < 80.0


@pytest.mark.parametrize("code", [0x0A, 0x0B, 0x0C, 0x0E, 0x0F])
async def test_major_faults_raise_typed_errors_and_clear_by_reset(fake, gripper, code):
    await gripper.activate()
    fake.inject_fault(code)
    with pytest.raises(E.GripperMajorFault) as info:
        await gripper.move(20.0)
    assert info.value.code == code and type(info.value) is E.FAULT_CLASSES[code]
    st = await gripper.clear_fault()
    assert st.activated and st.gFLT == 0
    assert (await gripper.move(20.0)).outcome == "reached"


async def test_over_temperature_blocks_moves_until_it_clears(fake, gripper):
    await gripper.activate()
    fake.inject_fault(0x08)
    with pytest.raises(E.GripperOverTemperature):
        await gripper.move(30.0)
    fake.model.minor_until = 0.0  # cooled down
    assert (await gripper.move(30.0)).outcome == "reached"


async def test_action_without_activation_is_fault_07(gripper):
    await gripper.reset()
    with pytest.raises(E.GripperActivationRequired):  # the driver's own check
        await gripper.move(30.0)
    # The gripper's answer to rGTO = 1 without rACT: fault 0x07.
    await gripper.write_command(encode_command(act=False, gto=True, position=50))
    st = await gripper.read_status()
    assert isinstance(st.fault(), E.GripperActivationRequired) and st.gACT == 0


async def test_move_during_activation_waits_through_fault_05(fake, gripper):
    await gripper.reset()
    await gripper.write_command(encode_command(act=True))
    await gripper.write_command(encode_command(act=True, gto=True, position=120, speed=255))
    assert (await gripper.read_status()).gFLT == 0x05
    r = await gripper._await_move_end(120)
    assert r.outcome == "reached" and r.position_count == 120


async def test_no_communication_fault_09_shows_once(fake, gripper):
    await gripper.activate()
    fake.model._last_request -= 2.0  # as if the host had been silent for 2 s
    st = await gripper.read_status()
    assert isinstance(st.fault(), E.GripperNoCommunication)
    assert (await gripper.read_status()).gFLT == 0


async def test_crc_errors_retry_then_no_response(fake, gripper):
    fake.corrupt_replies = 1
    assert (await gripper.read_status()).gACT == 0  # pymodbus retried once
    fake.corrupt_replies = 10
    with pytest.raises(E.RobotiqNoResponse):
        await gripper.read_status()
    fake.corrupt_replies = 0
    fake.drop_reply_bytes = 3
    assert (await gripper.read_status()).gACT == 0


async def test_empty_status_reply_is_asked_again_then_a_protocol_error(fake, gripper):
    fake.empty_read_replies = 1  # well framed, good CRC, byte count 0
    assert (await gripper.read_status()).gACT == 0
    assert gripper.short_replies == 1 and fake.empty_read_replies == 0
    tries = gripper.config.retries + 1
    fake.empty_read_replies = 10
    with pytest.raises(E.RobotiqProtocolError, match=rf"returned 0 registers \({tries} tries\)"):
        await gripper.read_status()
    assert fake.empty_read_replies == 10 - tries


async def test_wrong_device_id_is_silence(fake):
    async with Gripper(cfg(fake.port, device_id=5)) as g:
        with pytest.raises(E.RobotiqNoResponse):
            await g.read_status()
    assert fake.replies == 0


async def test_stall_then_recover(fake, gripper):
    fake.stalled = True
    with pytest.raises(E.RobotiqNoResponse):
        await gripper.read_status()
    fake.stalled = False
    assert (await gripper.read_status()).gSTA == Activation.RESET


async def test_modbus_exception_is_a_protocol_error(gripper):
    with pytest.raises(E.RobotiqProtocolError):
        await gripper._exchange("read_input_registers", 3000, count=1)


async def test_unplug_and_reconnect_on_the_same_path(tmp_path):
    link = tmp_path / "ttyGRIPPER"
    async with FakeGripper(activation_s=0.2, link=link) as fake:
        async with Gripper(cfg(str(link))) as g:
            await g.activate()
            fake.unplug()
            asyncio.get_running_loop().call_later(0.2, fake.replug)
            st = await g.read_status()
            assert g.reconnects == 1
            assert st.activated  # activation survives the host's link going away
            assert (await g.move(30.0)).outcome == "reached"


async def test_unplug_without_replug_is_a_link_error(tmp_path):
    link = tmp_path / "ttyGRIPPER"
    async with FakeGripper(activation_s=0.2, link=link) as fake:
        async with Gripper(cfg(str(link), reconnect_timeout_s=0.3)) as g:
            await g.read_status()
            fake.unplug()
            with pytest.raises(E.RobotiqLinkError):
                await g.read_status()


async def test_missing_port():
    with pytest.raises(E.RobotiqLinkError):
        await Gripper(cfg("/dev/does-not-exist-robotiq")).connect()


async def test_status_polling(gripper):
    seen = 0
    t0 = time.monotonic()
    async for _st in gripper.status_stream(hz=200):
        seen += 1
        if seen == 30 or time.monotonic() - t0 > WAIT_S:
            break
    assert seen == 30


async def test_2f140_model():
    async with FakeGripper(activation_s=0.2, model="2F-140") as fake:
        async with Gripper(cfg(fake.port, model="2F-140")) as g:
            await g.activate()
            assert await g.width_mm() == pytest.approx(140.0)
            r = await g.move(120.0, speed_mm_s=250)
            assert r.outcome == "reached" and r.width_mm == pytest.approx(120.0, abs=0.7)


async def test_move_timeout(fake):
    async with Gripper(cfg(fake.port, move_timeout_s=0.3)) as g:
        await g.activate()
        with pytest.raises(E.GripperMoveTimeout):
            await g.move(0.0, speed_mm_s=20)  # 85 mm at 20 mm/s takes over 4 s


async def test_controller_fault_is_typed(fake, gripper):
    await gripper.activate()
    fake.model.kFLT = 0xC
    with pytest.raises(E.GripperControllerFault, match="emergency stop"):
        await gripper.move(30.0)


async def test_auto_release_ends_in_fault_0f_and_clears(fake, gripper):
    await gripper.activate()
    await gripper.move(60.0)
    st = await gripper.auto_release(opening=True)
    assert st.gFLT == 0x0F and st.gPO == fake.spec.open_count
    with pytest.raises(E.GripperAutoReleaseDone):
        await gripper.move(30.0)
    assert (await gripper.clear_fault()).activated


async def test_stroke_calibration_from_config(fake):
    calib = [(3, 80.0), (230, 2.0)]
    async with Gripper(cfg(fake.port, stroke_calibration=calib)) as g:
        await g.activate()
        assert await g.width_mm() == pytest.approx(80.0)
        r = await g.move(41.0)
        assert r.position_count == round(3 + 227 * (80 - 41) / 78)
        assert r.width_mm == pytest.approx(41.0, abs=0.4)


class LateWorld(KinematicWorld):
    """A world whose time stands still while ``frozen`` (a host stall in the simulated cell):
    its fingers and their servo set-point stay where they were, then catch up."""

    def __init__(self) -> None:
        super().__init__()
        self.frozen: float | None = None

    def finger_opening(self) -> float:
        return super().finger_opening() if self.frozen is None else self.frozen

    def finger_setpoint(self) -> float:
        return super().finger_setpoint() if self.frozen is None else self.frozen


async def test_late_fingers_are_not_an_object():
    # A stalled world is not a blocked finger: the close goes on to 'reached' once the world
    # catches up (before: "object detected" at the pre-grasp opening, then 'reached' there).
    world = LateWorld()
    async with FakeGripper(world, activation_s=0.2) as f, Gripper(cfg(f.port)) as g:
        await g.activate()
        r = await g.move(40.0)
        assert r.outcome == "reached"
        world.frozen = world.finger_opening()
        move = asyncio.create_task(g.move(0.0))
        st = await wait_status(
            g, lambda s: s.gPR > r.position_count and s.gPO > r.position_count + 20
        )
        assert st.gOBJ == 0  # still moving, not "object detected"
        world.frozen = None
        r = await asyncio.wait_for(move, WAIT_S)
        assert r.outcome == "reached" and r.width_mm == pytest.approx(0.0, abs=0.5)


async def test_aim_retargets_the_fingers_while_they_move(fake, gripper):
    """``aim``: one FC23 exchange sets a new target without waiting; the fingers head for the
    newest one (the continuous regrasp streams them)."""
    await gripper.activate()
    await gripper.move(10.0)
    first = await gripper.aim(60.0, speed_mm_s=20)
    assert first.outcome == "moving"
    await wait_status(gripper, lambda s: gripper.stroke.to_mm(s.gPO) > 20.0)
    out = await gripper.aim(30.0, speed_mm_s=150)  # a new target mid-move
    deadline = time.monotonic() + 5.0
    while out.outcome == "moving" and time.monotonic() < deadline:
        out = await gripper.aim(30.0, speed_mm_s=150)
    assert out.outcome == "reached" and out.width_mm == pytest.approx(30.0, abs=0.5)


async def test_aim_raises_a_fault_the_status_shows(fake, gripper):
    await gripper.activate()
    fake.inject_fault(0x0B)
    with pytest.raises(E.GripperFault):
        await gripper.aim(40.0)


class _SwallowingClient:
    """A pymodbus client whose read swallows a cancellation and returns the reply anyway, as
    ``asyncio.wait_for`` on Python 3.11 does when the reply lands in the same loop pass."""

    connected = True

    def __init__(self, reply) -> None:
        self.reply, self.started = reply, asyncio.Event()

    async def read_holding_registers(self, *args, **kwargs):
        self.started.set()
        try:
            await asyncio.sleep(10)
        except asyncio.CancelledError:
            pass
        return self.reply

    read_input_registers = read_holding_registers


async def test_a_cancellation_swallowed_by_pymodbus_is_raised_again(fake, gripper):
    """A 2F poll cancelled while pymodbus waits must end cancelled, not return: the health
    watcher's keep-alive ran on after such a cancel and a trial's teardown hung (session 13)."""
    await gripper.activate()
    real = gripper._client
    reply = await real.read_input_registers(0x07D0, count=3, device_id=gripper.config.device_id)
    gripper._client = _SwallowingClient(reply)
    try:
        task = asyncio.create_task(gripper.read_status())
        await asyncio.wait_for(gripper._client.started.wait(), 5.0)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await asyncio.wait_for(task, 5.0)
    finally:
        gripper._client = real


async def test_an_exchange_in_cleanup_after_a_cancel_still_runs(fake, gripper):
    """Cleanup under a cancellation already delivered (the gripper's hold after an abort)
    is not cut short: only a cancel that arrives during the exchange counts."""
    await gripper.activate()
    done = asyncio.Event()

    async def cancelled_then_cleans_up() -> None:
        try:
            await asyncio.sleep(10)
        except asyncio.CancelledError:
            await gripper.read_status()  # the hold: cancelling() is 1 all along
            done.set()
            raise

    task = asyncio.create_task(cancelled_then_cleans_up())
    await asyncio.sleep(0)
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await asyncio.wait_for(task, 5.0)
    assert done.is_set()
