"""The UR drivers against the fake controller through a hostile TCP relay
(tests/doubles/hostile_link.py): RTDE, the secondary script interface and the
dashboard keep decoding one-byte, randomly cut and coalesced streams, come back after a reset
or a stall, and fail with their own lost-link error (a ``ConnectionError``) when the link
stays unusable. Assertions are on events, counters and error types, never on wall-clock."""

from __future__ import annotations

import asyncio
import contextlib
import itertools
from collections.abc import AsyncIterator

import numpy as np
import pytest
from doubles.hostile_link import Hostility, TcpRelay

from sdi_hw.config.ur import URConfig
from sdi_hw.drivers.ur import program_client
from sdi_hw.drivers.ur.arm import Arm
from sdi_hw.drivers.ur.dashboard import DashboardClient
from sdi_hw.drivers.ur.errors import LinkLost, ScriptError, URError
from sdi_hw.drivers.ur.rtde import client as rtde_session
from sdi_hw.drivers.ur.rtde.client import RTDEClient
from sdi_hw.fakes.ur.controller import FakeURController

WAIT = 10.0  # generous: the other core may be busy
OUTS = ["timestamp", "actual_TCP_pose", "runtime_state"]
INS = {"cmd": ["input_int_register_24", "input_double_register_24"]}
PORTS = ("rtde", "primary", "secondary", "realtime", "dashboard")


@pytest.fixture
async def ctrl() -> AsyncIterator[FakeURController]:
    c = FakeURController(version="5.x", unlock_delay_s=0.2)
    await c.start()
    try:
        yield c
    finally:
        await c.stop()


@contextlib.asynccontextmanager
async def relays(
    ctrl: FakeURController, up: Hostility, down: Hostility
) -> AsyncIterator[dict[str, TcpRelay]]:
    """One relay per controller port, each direction its own seed."""
    out: dict[str, TcpRelay] = {}
    try:
        for i, name in enumerate(PORTS):
            r = TcpRelay(
                "127.0.0.1",
                ctrl.ports[name],
                up=Hostility(**(vars(up) | {"seed": up.seed + 2 * i})),
                down=Hostility(**(vars(down) | {"seed": down.seed + 2 * i + 1})),
            )
            await r.start()
            out[name] = r
        yield out
    finally:
        for r in out.values():
            await r.stop()


def rtde_client(port: int, frequency_hz: float = 500.0, **kw) -> RTDEClient:
    return RTDEClient(
        "127.0.0.1",
        port,
        outputs=OUTS,
        inputs=INS,
        frequency_hz=frequency_hz,
        connect_timeout_s=WAIT,
        **kw,
    )


async def take_states(c: RTDEClient, n: int) -> list:
    states = []
    async with asyncio.timeout(WAIT):
        async for s in c.states():
            states.append(s)
            if len(states) >= n:
                return states
    return states


def unbroken(states: list, period_s: float, ctrl: FakeURController) -> bool:
    """In order, and every gap one the controller made itself (cycles it skipped on a starved
    host, logged as ``cycles_skipped``), none the link made (a lost or reordered package)."""
    skips = [e.timestamp for e in ctrl.log.find("cycles_skipped")]
    for a, b in itertools.pairwise(s["timestamp"] for s in states):
        if b <= a:
            return False
        if b - a > 1.5 * period_s and not any(a - period_s <= t <= b + period_s for t in skips):
            return False
    return True


# --- RTDE ------------------------------------------------------------------------------------


async def test_rtde_one_byte_writes_both_ways(ctrl: FakeURController) -> None:
    # Handshake and stream one byte per write; 25 Hz keeps the writes few enough for a
    # shared core. Every package decodes, none is lost, the inputs arrive.
    one = Hostility(max_piece=1)
    async with relays(ctrl, one, one) as r, rtde_client(r["rtde"].port, 25.0) as c:
        states = await take_states(c, 10)
        assert unbroken(states, 1 / 25, ctrl)
        assert not c.stats.errors
        c.write_inputs("cmd", [7, 0.25])
        await ctrl.log.wait_for("rtde_input", timeout=WAIT)
        assert ctrl.registers.in_int[24] == 7
    down, up = r["rtde"].down.stats, r["rtde"].up.stats
    assert down.one_byte_writes == down.writes > 300
    assert up.one_byte_writes == up.writes == up.bytes_in


async def test_rtde_random_cuts_and_coalesced_packages(ctrl: FakeURController) -> None:
    # 500 Hz cut at random into 1..97-byte writes and joined over 20 ms windows (about ten
    # packages per write): the stream decodes in order, no cycle counted missed.
    down = Hostility(max_piece=97, coalesce_s=0.02, seed=11)
    async with relays(ctrl, Hostility(max_piece=5, seed=3), down) as r:
        async with rtde_client(r["rtde"].port) as c:
            states = await take_states(c, 300)
            assert unbroken(states, 1 / 500, ctrl)
            assert not c.stats.errors
    assert r["rtde"].down.stats.most_reads_joined >= 3


async def test_rtde_delayed_pieces_still_decode(ctrl: FakeURController) -> None:
    down = Hostility(max_piece=40, delay_s=0.002, seed=5)
    async with relays(ctrl, Hostility(delay_s=0.005), down) as r:
        async with rtde_client(r["rtde"].port, 125.0) as c:
            states = await take_states(c, 50)
            assert unbroken(states, 1 / 125, ctrl)
            assert not c.stats.errors


async def test_rtde_reset_is_lost_then_reconnected(ctrl: FakeURController) -> None:
    async with relays(ctrl, Hostility(), Hostility()) as r:
        async with rtde_client(r["rtde"].port) as c:
            await take_states(c, 5)
            c.handshaken.clear()
            r["rtde"].reset()
            async with asyncio.timeout(WAIT):
                await c.disconnected.wait()
                await c.handshaken.wait()
            assert isinstance(c.stats.errors[0], LinkLost)
            assert c.stats.connections == 2
            assert len(await take_states(c, 5)) == 5


async def test_rtde_stall_beyond_the_silence_bound_is_lost_then_reconnected(
    ctrl: FakeURController,
) -> None:
    async with relays(ctrl, Hostility(), Hostility()) as r:
        async with rtde_client(r["rtde"].port, silence_timeout_s=0.3) as c:
            await take_states(c, 5)
            c.handshaken.clear()
            r["rtde"].down.stall()  # the link hangs, nothing closes it
            async with asyncio.timeout(WAIT):
                await c.disconnected.wait()
            err = c.stats.errors[0]
            assert isinstance(err, LinkLost) and isinstance(err, ConnectionError)
            assert "no RTDE data" in str(err)
            r["rtde"].down.resume()
            async with asyncio.timeout(WAIT):
                await c.handshaken.wait()
            assert len(await take_states(c, 5)) == 5


async def test_rtde_unusable_link_fails_waiters_with_link_lost(ctrl: FakeURController) -> None:
    # A half-open link (the peer vanished without a FIN) and no way back: waiting for a state
    # fails with LinkLost, not a hang, and stays failing while the relay refuses.
    async with relays(ctrl, Hostility(), Hostility()) as r:
        async with rtde_client(r["rtde"].port, silence_timeout_s=0.3) as c:
            await take_states(c, 5)
            r["rtde"].refuse = True
            r["rtde"].down.blackhole()
            with pytest.raises(LinkLost):
                await c.wait_for(lambda s: False, WAIT)
            with pytest.raises(LinkLost):
                await c.wait_for(lambda s: False, WAIT)
            assert not c.is_streaming
            async with asyncio.timeout(WAIT):  # it keeps trying, and is refused each time
                await r["rtde"].changes.until(lambda: r["rtde"].accepted >= 3)
            with pytest.raises(LinkLost):
                await c.wait_for(lambda s: False, WAIT)


# --- the whole arm: RTDE, script upload on primary, messages on secondary, dashboard ----------


@pytest.fixture(autouse=True)
def slack_bounds(monkeypatch: pytest.MonkeyPatch) -> None:
    """The driver's bounds for a real controller (a handshake reply within 2 s, the program
    running within 5 s of its upload, the script error's text within 0.2 s of the stop) are
    not what these tests try (the silence bound is, where a test sets it):
    here every relay pumps in the test's one loop beside the fake controller, and a loaded
    host stretches that. Generous ones, so the tests are about what the links do to bytes."""
    monkeypatch.setattr(program_client, "PROGRAM_START_TIMEOUT_S", 30.0)
    monkeypatch.setattr(program_client, "SCRIPT_ERROR_GRACE_S", 5.0)
    monkeypatch.setattr(rtde_session, "REPLY_TIMEOUT_S", 10.0)


def slack_arm(r: dict[str, TcpRelay]) -> Arm:
    """An arm through the relays whose RTDE silence bound rides out a loaded host's loop
    stalls (the backlog then crosses two more hops); the bound itself is the RTDE tests'."""
    arm = Arm(arm_config(r))
    arm.rtde.silence_timeout_s = 5.0
    return arm


def arm_config(r: dict[str, TcpRelay]) -> URConfig:
    return URConfig(
        rtde_port=r["rtde"].port,
        primary_port=r["primary"].port,
        secondary_port=r["secondary"].port,
        realtime_port=r["realtime"].port,
        dashboard_port=r["dashboard"].port,
        unlock_delay_s=0.2,
        # The heartbeat crosses a relay in a loaded loop (the watchdog's own test is
        # test_ur_arm_fake's); 125 Hz: every relay pumps in this one loop beside the fake
        # controller, the 500 Hz stream through the relay is the RTDE tests'.
        watchdog_s=2.0,
        frequency_hz=125.0,
    )


async def test_arm_connects_and_moves_over_cut_and_coalesced_links(ctrl: FakeURController) -> None:
    # The control program goes up the secondary interface in 1..64-byte writes; robot messages,
    # RTDE and dashboard replies come back cut and joined. The arm connects, moves, stops.
    up = Hostility(max_piece=64, seed=21)
    down = Hostility(max_piece=1024, coalesce_s=0.01, seed=22)
    async with relays(ctrl, up, down) as r:
        async with slack_arm(r) as arm:
            assert ctrl.log.find("program_started")
            target = np.array(arm.tcp_pose())
            target[2] += 0.005
            await arm.move_l(target, speed_m_s=0.05, accel_m_s2=0.5)
            assert np.allclose(arm.tcp_pose()[:3], target[:3], atol=1e-3)
            assert await arm.dashboard.robot_mode() == "RUNNING"
    # the control program really went up the secondary interface in pieces
    assert r["secondary"].up.stats.writes > 150
    assert r["secondary"].down.stats.bytes_out > 0


async def test_arm_command_over_a_dead_link_is_link_lost(ctrl: FakeURController) -> None:
    async with relays(ctrl, Hostility(), Hostility()) as r:
        async with slack_arm(r) as arm:
            r["rtde"].refuse = True
            r["rtde"].reset()
            target = np.array(arm.tcp_pose())
            target[2] += 0.005
            async with asyncio.timeout(WAIT):
                await arm.rtde.disconnected.wait()
            with pytest.raises(LinkLost):
                await arm.move_l(target, speed_m_s=0.05, accel_m_s2=0.5)


async def test_script_error_arrives_over_cut_messages(ctrl: FakeURController) -> None:
    # The runtime exception comes back on the secondary interface one byte a write, and is
    # the driver's ScriptError with the controller's line; the arm recovers by a new upload.
    async with relays(ctrl, Hostility(), Hostility()) as r:
        async with slack_arm(r) as arm:
            r["secondary"].down.set(Hostility(max_piece=1, seed=41))
            p = arm.tcp_pose()
            p[:3] = [1.25, 1.25, 0.5]  # inside the workspace box, beyond the UR10's reach
            with pytest.raises(ScriptError, match="inverse kinematics") as info:
                await arm.move_l(p, timeout_s=WAIT)
            assert info.value.line > 0
            await arm.rtde.wait_for(lambda s: s["runtime_state"] != 2, WAIT)
            await arm.upload_program()
            await arm.idle()
    assert r["secondary"].down.stats.one_byte_writes > 100


# --- dashboard -------------------------------------------------------------------------------


async def test_dashboard_one_byte_replies(ctrl: FakeURController) -> None:
    one = Hostility(max_piece=1)
    async with relays(ctrl, one, one) as r:
        async with DashboardClient("127.0.0.1", r["dashboard"].port) as d:
            assert d.greeting.startswith("Connected: Universal Robots Dashboard Server")
            assert await d.robot_mode() in ("POWER_OFF", "IDLE", "RUNNING")
            assert (await d.polyscope_version()).startswith("URSoftware")
            assert await d.is_in_remote_control() in (True, False)
    assert r["dashboard"].down.stats.one_byte_writes > 50


async def test_dashboard_stalled_reply_is_link_lost_and_the_link_dropped(
    ctrl: FakeURController,
) -> None:
    async with relays(ctrl, Hostility(), Hostility()) as r:
        async with DashboardClient("127.0.0.1", r["dashboard"].port) as d:
            await d.robot_mode()
            r["dashboard"].down.stall()
            with pytest.raises(LinkLost, match="no dashboard reply") as info:
                await d.robot_mode()
            assert isinstance(info.value, ConnectionError) and isinstance(info.value, URError)
            assert not d.connected  # a late reply can never pair with the next command
            r["dashboard"].down.resume()
            with pytest.raises(LinkLost, match="not connected"):
                await d.robot_mode()
            await d.connect()
            assert await d.robot_mode()


async def test_dashboard_reset_mid_command_is_link_lost(ctrl: FakeURController) -> None:
    async with relays(ctrl, Hostility(), Hostility()) as r:
        async with DashboardClient("127.0.0.1", r["dashboard"].port) as d:
            await d.robot_mode()
            r["dashboard"].up.stall()  # the command stays in the relay ...
            pending = asyncio.create_task(d.robot_mode())
            await asyncio.sleep(0.05)
            r["dashboard"].reset()  # ... and the link goes down under it
            with pytest.raises(LinkLost):
                async with asyncio.timeout(WAIT):
                    await pending
