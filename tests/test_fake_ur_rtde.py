"""The fake's RTDE server on loopback: handshake, recipes, stream, inputs, errors, faults."""

from __future__ import annotations

import asyncio
import itertools
import struct
import time

import pytest
from test_fake_ur_helpers import WAIT, RawRTDE, running

from sdi_hw.fakes.ur.controller import CATCH_UP_S


async def test_handshake_protocol_version_and_controller_version():
    async with running(version="5.x") as ctrl:
        c = await RawRTDE.connect(ctrl.ports["rtde"])
        assert await c.request("V", struct.pack(">H", 2)) == b"\x01"
        assert await c.request("V", struct.pack(">H", 3)) == b"\x00"  # unknown version refused
        assert struct.unpack(">IIII", await c.request("v")) == (5, 11, 1, 108318)
        body = await c.request("O", struct.pack(">d", 500.0) + b"timestamp,actual_TCP_pose,")
        assert body[0] == 1 and body[1:] == b"DOUBLE,VECTOR6D"
        assert await c.request("S") == b"\x01"
        data = await c.next_data()
        assert data[0] == 1 and len(data) == 1 + 8 + 48
        ts, *pose = struct.unpack(">d6d", data[1:])
        assert ts > 0
        assert pose == pytest.approx(list(ctrl.tcp_pose), abs=1e-9)
        assert await c.request("P") == b"\x01"
        await c.close()


async def test_cb3_version_limits_rate_to_125_hz():
    async with running(version="3.x") as ctrl:
        c = await RawRTDE.connect(ctrl.ports["rtde"])
        assert struct.unpack(">IIII", await c.request("v"))[0] == 3
        types = await c.handshake(["timestamp"], freq=500.0)  # above the CB3 maximum
        assert types == ["DOUBLE"]
        assert await c.request("S") == b"\x00"  # the recipe was refused
        assert await c.handshake(["timestamp", "ft_raw_wrench"], freq=125.0) == [
            "DOUBLE",
            "NOT_FOUND",
        ]
        types = await c.handshake(["timestamp"], freq=125.0)
        assert await c.request("S") == b"\x01"
        a = struct.unpack(">d", (await c.next_data())[1:])[0]
        b = struct.unpack(">d", (await c.next_data())[1:])[0]
        assert b - a == pytest.approx(0.008)
        await c.close()


async def test_not_found_output_gives_recipe_zero_and_no_stream():
    async with running() as ctrl:
        c = await RawRTDE.connect(ctrl.ports["rtde"])
        assert await c.request("V", struct.pack(">H", 2)) == b"\x01"
        body = await c.request("O", struct.pack(">d", 125.0) + b"timestamp,no_such_var")
        assert body[0] == 0
        assert body[1:].decode().split(",") == ["DOUBLE", "NOT_FOUND"]
        assert await c.request("S") == b"\x00"
        await c.close()


async def test_inputs_ids_count_up_in_use_and_release():
    async with running() as ctrl:
        a = await RawRTDE.connect(ctrl.ports["rtde"])
        b = await RawRTDE.connect(ctrl.ports["rtde"])
        await a.handshake(["timestamp"])
        await b.handshake(["timestamp"])
        r1 = await a.request("I", b"input_int_register_24,input_double_register_24")
        assert r1 == b"\x01INT32,DOUBLE"
        r2 = await a.request("I", b"input_int_register_25")
        assert r2[0] == 2  # ids count up per connection
        assert await a.request("I", b"bogus_input") == b"\x00NOT_FOUND"
        assert (await a.request("I", b"input_int_register_26"))[0] == 3  # a refusal uses no id
        busy = await b.request("I", b"input_int_register_30,input_int_register_24")
        assert busy == b"\x00INT32,IN_USE"
        nf = await b.request("I", b"input_int_register_31,nope")
        assert nf == b"\x00INT32,NOT_FOUND"
        await a.close()
        # ownership is released when the owner disconnects
        await ctrl.wait_until(lambda: "input_int_register_24" not in ctrl.input_owner, WAIT)
        again = await b.request("I", b"input_int_register_24")
        assert again == b"\x01INT32"
        await b.close()


async def test_input_package_applies_registers_and_wrong_length_gets_text_message():
    async with running() as ctrl:
        c = await RawRTDE.connect(ctrl.ports["rtde"])
        await c.handshake(["timestamp"])
        rid = (await c.request("I", b"input_int_register_24,input_double_register_25"))[0]
        t0 = time.monotonic()
        c.send("U", bytes([rid]) + struct.pack(">id", -42, 2.5))
        await ctrl.log.wait_for("rtde_input", since=t0, timeout=WAIT)
        assert ctrl.in_int[24] == -42 and ctrl.in_double[25] == 2.5
        c.send("U", bytes([rid]) + struct.pack(">i", 1))  # too short for the recipe
        c.send("U", bytes([77]) + struct.pack(">i", 1))  # unknown recipe id
        msgs = []
        while len(msgs) < 2:
            t, body = await c.read()
            if t == "M":
                n = body[0]
                msgs.append(body[1 : 1 + n].decode())
        assert "needs 12 bytes" in msgs[0]
        assert "unknown input recipe id 77" in msgs[1]
        assert ctrl.in_int[24] == -42  # the bad packages were ignored
        await c.close()


async def test_stream_timestamps_on_schedule_and_several_clients():
    async with running() as ctrl:
        fast = await RawRTDE.connect(ctrl.ports["rtde"])
        slow = await RawRTDE.connect(ctrl.ports["rtde"])
        await fast.handshake(["timestamp", "robot_mode"], freq=500.0)
        await slow.handshake(["timestamp"], freq=100.0)
        assert await fast.request("S") == b"\x01"
        assert await slow.request("S") == b"\x01"
        ts_fast = [struct.unpack(">di", (await fast.next_data())[1:])[0] for _ in range(50)]
        ts_slow = [struct.unpack(">d", (await slow.next_data())[1:])[0] for _ in range(10)]
        steps = [round((b - a) / 0.002) for a, b in itertools.pairwise(ts_fast)]
        # on schedule: every step is a whole number of 2 ms cycles (skips only if CPU-starved)
        assert all(
            abs((b - a) - s * 0.002) < 1e-9
            for a, b, s in zip(ts_fast, ts_fast[1:], steps, strict=False)
        )
        assert sum(s == 1 for s in steps) >= 40
        gaps = [round((b - a) / 0.002) for a, b in itertools.pairwise(ts_slow)]
        assert all(g % 5 == 0 for g in gaps)  # 100 Hz = every 5th cycle
        await fast.close()
        await slow.close()


async def test_protocol_1_outputs_have_no_recipe_id():
    async with running() as ctrl:
        c = await RawRTDE.connect(ctrl.ports["rtde"])
        assert await c.request("V", struct.pack(">H", 1)) == b"\x01"
        assert await c.request("O", b"timestamp,runtime_state") == b"DOUBLE,UINT32"
        assert await c.request("S") == b"\x01"
        data = await c.next_data()
        assert len(data) == 8 + 4
        await c.close()


async def test_malformed_package_from_client_closes_connection():
    async with running() as ctrl:
        c = await RawRTDE.connect(ctrl.ports["rtde"])
        c.w.write(b"\x00\x01V")
        t, body = await c.read()
        assert t == "M" and b"malformed" in body
        async with asyncio.timeout(WAIT):
            assert await c.r.read() == b""
        await c.close()


async def test_fault_drop_stall_and_corrupt():
    async with running() as ctrl:
        c = await RawRTDE.connect(ctrl.ports["rtde"])
        await c.handshake(["timestamp"])
        assert await c.request("S") == b"\x01"
        await c.next_data()
        # stall: nothing arrives for a while, then the stream resumes (newest data, not a backlog)
        t_stall = ctrl.timestamp
        ctrl.faults.stall("rtde", 0.3)
        while True:  # skip what was in flight before the stall
            after = struct.unpack(">d", (await c.next_data())[1:])[0]
            if after > t_stall:
                break
        assert after >= t_stall + 0.3 - CATCH_UP_S - ctrl.dt  # the clock may lag that much
        # corrupt: a header whose size is below 3
        ctrl.faults.corrupt_next("rtde")
        while True:
            head = await asyncio.wait_for(c.r.readexactly(3), WAIT)
            size = struct.unpack(">H", head[:2])[0]
            if size < 3:
                break
            await c.r.readexactly(size - 3)
        # drop: the connection is closed by the controller
        ctrl.faults.drop("rtde")
        async with asyncio.timeout(WAIT):
            while await c.r.read(65536):
                pass
        await c.close()
        # and the server still accepts a new client with the full handshake
        d = await RawRTDE.connect(ctrl.ports["rtde"])
        await d.handshake(["timestamp"])
        assert await d.request("S") == b"\x01"
        await d.next_data()
        await d.close()


async def test_speed_slider_input_sets_target_speed_fraction():
    async with running() as ctrl:
        c = await RawRTDE.connect(ctrl.ports["rtde"])
        await c.handshake(["target_speed_fraction", "speed_scaling"])
        rid = (await c.request("I", b"speed_slider_mask,speed_slider_fraction"))[0]
        assert await c.request("S") == b"\x01"
        c.send("U", bytes([rid]) + struct.pack(">Id", 1, 0.5))
        async with asyncio.timeout(WAIT):
            while True:
                frac, _ = struct.unpack(">dd", (await c.next_data())[1:])
                if frac == 0.5:
                    break
        await c.close()


async def test_inputs_can_stay_in_use_for_a_moment_after_disconnect():
    async with running(input_release_delay_s=0.3) as ctrl:
        a = await RawRTDE.connect(ctrl.ports["rtde"])
        await a.handshake(["timestamp"])
        assert (await a.request("I", b"input_int_register_40"))[0] == 1
        await a.close()
        b = await RawRTDE.connect(ctrl.ports["rtde"])
        await b.handshake(["timestamp"])
        await ctrl.log.wait_for("rtde_disconnect", 0.0, WAIT)
        assert await b.request("I", b"input_int_register_40") == b"\x00IN_USE"
        await ctrl.wait_until(lambda: "input_int_register_40" not in ctrl.input_owner, WAIT)
        assert await b.request("I", b"input_int_register_40") == b"\x01INT32"  # retry works
        await b.close()


def _hog_the_loop(seconds: float) -> None:
    """Keep the event loop busy, as a CPU-starved controller would be."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pass


async def test_a_starved_controller_skips_cycles_and_timestamp_jumps():
    async with running() as ctrl:
        c = await RawRTDE.connect(ctrl.ports["rtde"])
        await c.handshake(["timestamp"])
        assert await c.request("S") == b"\x01"
        before = struct.unpack(">d", (await c.next_data())[1:])[0]
        _hog_the_loop(0.3)  # longer than the 0.1 s the clock catches up on
        ev = await ctrl.log.wait_for("cycles_skipped", 0.0, WAIT)
        assert ev.detail["count"] >= 100
        assert ctrl.skipped_cycles >= 100
        stamps = [struct.unpack(">d", (await c.next_data())[1:])[0] for _ in range(20)]
        steps = [round((b - a) / ctrl.dt) for a, b in itertools.pairwise([before, *stamps])]
        assert max(steps) >= 100  # the client sees the gap in timestamp, not a backlog


async def test_a_short_delay_is_caught_up_cycle_by_cycle():
    async with running() as ctrl:
        c = await RawRTDE.connect(ctrl.ports["rtde"])
        await c.handshake(["timestamp"])
        assert await c.request("S") == b"\x01"
        before = struct.unpack(">d", (await c.next_data())[1:])[0]
        _hog_the_loop(0.03)  # 15 cycles late: every one is still computed and sent
        stamps = [struct.unpack(">d", (await c.next_data())[1:])[0] for _ in range(40)]
        steps = [round((b - a) / ctrl.dt) for a, b in itertools.pairwise([before, *stamps])]
        assert all(s == 1 for s in steps)
        assert ctrl.skipped_cycles == 0
        await c.close()
