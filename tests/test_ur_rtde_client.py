"""RTDE client against scripted loopback servers: handshake, NOT_FOUND / IN_USE, stream,
missed cycles, input writes, reconnect with the handshake repeated, malformed packages."""

from __future__ import annotations

import asyncio
import struct

import pytest
from test_ur_support import RTDEScript, ScriptedRTDE, pkg

from sdi_hw.drivers.ur.errors import (
    ControllerRefused,
    InputInUse,
    LinkLost,
    ProtocolError,
    VariableNotFound,
)
from sdi_hw.drivers.ur.rtde import link as rtde_link
from sdi_hw.drivers.ur.rtde.client import RTDEClient

WAIT = 5.0  # generous: the other core may be busy
OUTS = ["timestamp", "actual_TCP_pose", "runtime_state"]
INS = {"cmd": ["input_int_register_24", "input_double_register_24"]}


def client(port: int, **kw) -> RTDEClient:
    kw.setdefault("outputs", OUTS)
    kw.setdefault("inputs", INS)
    return RTDEClient("127.0.0.1", port, connect_timeout_s=WAIT, **kw)


async def test_handshake_order_and_recipes() -> None:
    async with ScriptedRTDE() as srv, client(srv.port, frequency_hz=250) as c:
        types = [t for t, _ in srv.received[0]]
        assert types == ["V", "v", "O", "I", "S"]
        o = srv.received[0][2][1]
        assert struct.unpack(">d", o[:8])[0] == 250.0
        assert o[8:] == b"timestamp,actual_TCP_pose,runtime_state"
        assert c.output_recipe is not None and c.output_recipe.types[1] == "VECTOR6D"
        assert c.input_recipes["cmd"].recipe_id == 1
        assert str(c.controller_version) == "5.11.1.108318"
        state = await c.wait_for(lambda s: True, WAIT)
        assert state["actual_TCP_pose"] == (0.1, 0.2, 0.3, 0.0, 3.14, 0.0)
        assert state["runtime_state"] == 2


async def test_frequency_clamped_to_cb3() -> None:
    async with ScriptedRTDE(RTDEScript(version=(3, 15, 7, 1))) as srv:
        async with client(srv.port, frequency_hz=500) as c:
            assert c.frequency_hz == 125.0
            assert struct.unpack(">d", srv.received[0][2][1][:8])[0] == 125.0


async def test_text_message_during_handshake_is_skipped() -> None:
    async with ScriptedRTDE(RTDEScript(text_before_v=True)) as srv, client(srv.port) as c:
        assert c.text_messages[0].message == "hello"
        assert c.text_messages[0].source == "sim"


async def test_v2_refused_falls_back_to_v1() -> None:
    # The scripted server refuses v2; the client retries v1 and speaks the v1 layouts
    # (O without frequency, replies without recipe id, data packages without recipe id).
    async with ScriptedRTDE(RTDEScript(accept_v2=False)) as srv, client(srv.port) as c:
        assert [t for t, _ in srv.received[0]] == ["V", "V", "v", "O", "I", "S"]
        assert struct.unpack(">H", srv.received[0][1][1])[0] == 1
        assert srv.received[0][3][1] == b"timestamp,actual_TCP_pose,runtime_state"
        assert c.protocol == 1
        state = await c.wait_for(lambda s: True, WAIT)
        assert state["runtime_state"] == 2


async def test_not_found_is_a_clear_error() -> None:
    async with ScriptedRTDE() as srv:
        c = client(srv.port, outputs=["timestamp", "no_such_variable"])
        with pytest.raises(VariableNotFound, match="no_such_variable") as info:
            await c.connect()
        assert info.value.names == ["no_such_variable"]
        assert [t for t, _ in srv.received[0]] == ["V", "v", "O"]
        await c.close()


async def test_not_found_input() -> None:
    async with ScriptedRTDE() as srv:
        c = client(srv.port, inputs={"x": ["input_int_register_99x"]})
        with pytest.raises(VariableNotFound):
            await c.connect()
        await c.close()


async def test_in_use_is_a_clear_error() -> None:
    async with ScriptedRTDE(RTDEScript(in_use={"input_int_register_24"})) as srv:
        c = client(srv.port)
        with pytest.raises(InputInUse, match="input_int_register_24"):
            await c.connect()
        await c.close()


async def test_start_refused() -> None:
    async with ScriptedRTDE(RTDEScript(start_accepted=False)) as srv:
        c = client(srv.port)
        with pytest.raises(ControllerRefused, match="start"):
            await c.connect()
        await c.close()


async def test_silent_server_times_out() -> None:
    server = await asyncio.start_server(lambda r, w: None, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    try:
        c = client(port)
        with pytest.raises(LinkLost, match="no RTDE REQUEST_PROTOCOL_VERSION reply"):
            await c.connect()
        await c.close()
    finally:
        server.close()


async def test_connect_refused() -> None:
    server = await asyncio.start_server(lambda r, w: None, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    server.close()
    await server.wait_closed()
    with pytest.raises(LinkLost, match="connect"):
        await client(port).connect()


async def test_missed_cycles_counted_from_timestamp() -> None:
    # every package skips one cycle after three good ones: timestamps 0,1,2,3,5,6,7,8,10 …
    script = RTDEScript(skip_pattern=[1, 1, 1, 2])
    async with ScriptedRTDE(script) as srv, client(srv.port, frequency_hz=500) as c:
        seen = []
        async with asyncio.timeout(WAIT):
            async for s in c.states():
                seen.append(s)
                if len(seen) == 12:
                    break
        gaps = [s.missed_cycles for s in seen[1:]]
        assert sum(gaps) >= 2 and set(gaps) <= {0, 1}
        assert c.stats.missed_cycles >= 2
        assert c.is_fresh(cycles=1000)


async def test_input_writes_reach_the_server() -> None:
    async with ScriptedRTDE() as srv, client(srv.port) as c:
        c.write_inputs("cmd", [42, 1.5])
        async with asyncio.timeout(WAIT):
            await srv.inputs_seen.wait()
        u = next(p for t, p in srv.received[0] if t == "U")
        assert u == b"\x01" + struct.pack(">id", 42, 1.5)
        with pytest.raises(KeyError):
            c.write_inputs("nope", [1])


async def test_pause_and_start() -> None:
    async with ScriptedRTDE() as srv, client(srv.port) as c:
        await c.wait_for(lambda s: True, WAIT)
        await c.pause()
        await c.start()
        await c.wait_for(lambda s: True, WAIT)
        assert [t for t, _ in srv.received[0]][-2:] == ["P", "S"]


async def test_reconnect_after_drop_repeats_handshake() -> None:
    async with ScriptedRTDE() as srv, client(srv.port) as c:
        await c.wait_for(lambda s: True, WAIT)
        c.handshaken.clear()
        srv.drop_all()
        async with asyncio.timeout(WAIT):
            await c.disconnected.wait()
            await c.handshaken.wait()
        assert srv.connections == 2
        assert [t for t, _ in srv.received[1]] == ["V", "v", "O", "I", "S"]
        assert isinstance(c.stats.errors[0], LinkLost)
        state = await c.wait_for(lambda s: True, WAIT)
        assert state["runtime_state"] == 2


async def test_malformed_package_then_reconnect() -> None:
    async with ScriptedRTDE() as srv, client(srv.port) as c:
        await c.wait_for(lambda s: True, WAIT)
        c.handshaken.clear()
        srv.send_raw(b"\x00\x01\x55")  # size 1 < header: the stream cannot be trusted
        async with asyncio.timeout(WAIT):
            await c.handshaken.wait()
        assert isinstance(c.stats.errors[0], ProtocolError)
        assert "smaller than its header" in str(c.stats.errors[0])
        await c.wait_for(lambda s: True, WAIT)


async def test_wrong_length_data_package_is_a_protocol_error() -> None:
    async with ScriptedRTDE() as srv, client(srv.port) as c:
        await c.wait_for(lambda s: True, WAIT)
        c.handshaken.clear()
        srv.send_raw(pkg("U", b"\x01\x00\x00"))
        async with asyncio.timeout(WAIT):
            await c.handshaken.wait()
        assert "expected" in str(c.stats.errors[0])


async def test_in_use_retried_after_reconnect() -> None:
    # The first connection owns the registers; the second sees IN_USE twice, then succeeds.
    script = RTDEScript()
    async with ScriptedRTDE(script) as srv, client(srv.port) as c:
        await c.wait_for(lambda s: True, WAIT)
        script.in_use = {"input_int_register_24"}
        script.in_use_for_connections = 3  # connections 2 and 3 see IN_USE
        c.handshaken.clear()
        srv.drop_all()
        async with asyncio.timeout(WAIT):
            await c.handshaken.wait()
        assert srv.connections == 4
        assert sum(isinstance(e, InputInUse) for e in c.stats.errors) == 0  # retried silently
        await c.wait_for(lambda s: True, WAIT)


async def test_in_use_for_seconds_is_retried_until_it_clears(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    # A half-open link: the controller holds the inputs for the vanished connection until it
    # drops it, seconds later. The client keeps trying (with a warning), never gives up.
    monkeypatch.setattr(rtde_link, "IN_USE_QUIET_S", 0.05)
    monkeypatch.setattr(rtde_link, "RECONNECT_MAX_S", 0.02)
    script = RTDEScript()
    async with ScriptedRTDE(script) as srv, client(srv.port) as c:
        await c.wait_for(lambda s: True, WAIT)
        script.in_use = {"input_int_register_24"}
        script.in_use_for_connections = 40  # 39 reconnections see IN_USE
        c.handshaken.clear()
        srv.drop_all()
        async with asyncio.timeout(3 * WAIT):
            await c.handshaken.wait()
        assert srv.connections == 41
        assert c.fatal_error is None
        assert any("still trying" in r.getMessage() for r in caplog.records)
        await c.wait_for(lambda s: True, WAIT)


async def test_silence_while_started_is_link_lost() -> None:
    async with ScriptedRTDE(RTDEScript(stream=False)) as srv:
        c = client(srv.port, silence_timeout_s=0.2, reconnect=False)
        await c.connect()
        async with asyncio.timeout(WAIT):
            await c.disconnected.wait()
        assert "no RTDE data" in str(c.stats.errors[0])
        with pytest.raises(LinkLost):
            c.write_inputs("cmd", [1, 1.0])
        await c.close()


async def test_states_iterator_ends_on_link_loss() -> None:
    async with ScriptedRTDE() as srv, client(srv.port, reconnect=False) as c:
        await c.wait_for(lambda s: True, WAIT)
        with pytest.raises(LinkLost):
            async with asyncio.timeout(WAIT):
                async for _ in c.states():
                    srv.drop_all()


async def test_wait_for_fails_fast_on_link_loss() -> None:
    async with ScriptedRTDE() as srv, client(srv.port, reconnect=False) as c:
        await c.wait_for(lambda s: True, WAIT)
        waiter = asyncio.create_task(c.wait_for(lambda s: False, WAIT))
        await c.wait_for(lambda s: True, WAIT)  # the waiter is registered by now
        srv.drop_all()
        with pytest.raises(LinkLost):
            await waiter
        with pytest.raises(LinkLost):
            await c.wait_for(lambda s: False, WAIT)  # refused at once while down


async def test_wait_for_passes_predicate_errors() -> None:
    async with ScriptedRTDE() as srv, client(srv.port) as c:
        await c.wait_for(lambda s: True, WAIT)

        def boom(s: object) -> bool:
            raise ControllerRefused("from the predicate")

        with pytest.raises(ControllerRefused, match="from the predicate"):
            await c.wait_for(boom, WAIT)
        assert c.is_streaming  # the receive path survived


def test_writing_an_input_recipe_that_is_being_set_up_again_is_link_lost() -> None:
    # Between a drop and the repeated handshake the recipe is asked for but has no id yet: a
    # writer (the heartbeat) sees the link as down, not a programming error.
    client = RTDEClient(
        "127.0.0.1", 1, outputs=["actual_TCP_pose"], inputs={"heartbeat": ["input_int_register_24"]}
    )
    with pytest.raises(LinkLost, match="'heartbeat' is not set up yet"):
        client.write_inputs("heartbeat", [1])
    with pytest.raises(KeyError, match="no input recipe 'nope'"):
        client.write_inputs("nope", [1])
