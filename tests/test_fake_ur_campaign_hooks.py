"""The fake controller's fault hooks the campaign added (``bench/faults_table.toml``): the RTDE
peer gone half-open, the pendant's speed slider, the Remote / Local switch."""

from __future__ import annotations

import asyncio
import struct

import pytest
from test_fake_ur_helpers import WAIT, RawRTDE, running

from sdi_hw.drivers.ur.rtde.client import RTDEClient
from sdi_hw.fakes.ur import rtde_server


async def test_half_open_silences_the_open_connection_and_new_ones_work(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(rtde_server, "MAX_SEND_BUFFER", 20_000)
    async with running() as ctrl:
        old = await RawRTDE.connect(ctrl.ports["rtde"])
        await old.handshake(["timestamp"])
        assert await old.request("S") == b"\x01"
        await old.next_data()
        ctrl.faults.half_open()
        conn = next(iter(ctrl.rtde.conns))
        assert conn.vanished
        # Nothing more arrives on the vanished connection, and it is not closed ...
        with pytest.raises(TimeoutError):
            async with asyncio.timeout(0.2):
                while True:
                    await old.next_data()
        # ... while a new client handshakes and streams.
        new = await RawRTDE.connect(ctrl.ports["rtde"])
        await new.handshake(["timestamp"])
        assert await new.request("S") == b"\x01"
        await new.next_data()
        # Once a send buffer's worth is lost the controller drops it, as a client not reading.
        ev = await ctrl.log.wait_for("rtde_client_dropped", 0.0, WAIT)
        assert ev.detail["reason"] == "gone" and conn.lost_bytes > 20_000
        await ctrl.log.wait_for("rtde_disconnect", 0.0, WAIT)
        assert conn not in ctrl.rtde.conns
        await new.close()
        await old.close()


async def test_our_rtde_client_comes_back_after_a_half_open_link(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # The client notices the silence, reconnects, and meets IN_USE while the controller holds
    # its inputs for the vanished connection (here ~2 s, a real one's send buffer takes
    # longer); it keeps trying until the controller drops the dead client, then streams.
    monkeypatch.setattr(rtde_server, "MAX_SEND_BUFFER", 60_000)
    async with (
        running() as ctrl,
        RTDEClient(
            "127.0.0.1",
            ctrl.ports["rtde"],
            outputs=["timestamp", "actual_TCP_pose"],
            inputs={"cmd": ["input_int_register_24"]},
            silence_timeout_s=0.3,
        ) as c,
    ):
        await c.wait_for(lambda s: True, WAIT)
        c.handshaken.clear()
        ctrl.faults.half_open()
        async with asyncio.timeout(4 * WAIT):
            await c.handshaken.wait()
        dropped = await ctrl.log.wait_for("rtde_client_dropped", 0.0, WAIT)
        assert dropped.detail["reason"] == "gone"
        assert c.fatal_error is None
        c.latest = None  # a state from now on: the stream is back
        await c.wait_for(lambda s: True, WAIT)


async def test_the_speed_slider_shows_in_rtde_speed_scaling() -> None:
    async with running() as ctrl:
        c = await RawRTDE.connect(ctrl.ports["rtde"])
        await c.handshake(["speed_scaling", "target_speed_fraction"])
        assert await c.request("S") == b"\x01"
        assert struct.unpack(">dd", (await c.next_data())[1:]) == (1.0, 1.0)
        ctrl.faults.speed_slider(0.3)
        async with asyncio.timeout(WAIT):
            while struct.unpack(">dd", (await c.next_data())[1:]) != (0.3, 0.3):
                pass
        with pytest.raises(ValueError, match=r"speed slider fraction 1\.5: 0\.\.1"):
            ctrl.faults.speed_slider(1.5)
        await c.close()


async def test_leaving_remote_control_refuses_scripts_until_back() -> None:
    async with running() as ctrl:
        assert not ctrl.refuses_scripts()
        ctrl.faults.remote_control(on=False)
        assert ctrl.refuses_scripts() and not ctrl.remote_control
        ctrl.faults.remote_control(on=True)
        assert not ctrl.refuses_scripts()
