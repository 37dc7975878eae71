"""Faults keyed to the executive's state (``on_state``) and the simulated cell's control channel:
a state's fault fires on its first entry only (``every_entry``: on each), the channel lists and
fires hooks live, bad requests get a specific reply, and the executive's relay sends every state
it enters. The run faulting in the state it was injected in is ``tests/test_faults_campaign.py``.
"""

from __future__ import annotations

import asyncio
import json
import re
from pathlib import Path
from typing import Any

import pytest

from sdi_hw.config import load_cell_config
from sdi_hw.errors import ConfigError
from sdi_hw.executive.state_relay import open_state_relay
from sdi_hw.executive.states import machine_definition
from sdi_hw.fakes.cell import SimCell
from sdi_hw.fakes.faults import Fault, load_faults
from sdi_hw.run_states import PHASES, STATES

WAIT_S = 20.0


class Channel:
    """A test's client of the control channel: one request, one reply."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.reader, self.writer = reader, writer

    async def ask(self, req: dict[str, Any] | bytes) -> dict[str, Any]:
        line = req if isinstance(req, bytes) else json.dumps(req).encode() + b"\n"
        self.writer.write(line)
        reply = json.loads(await self.reader.readline())
        assert isinstance(reply, dict)
        return reply


async def channel(cell: SimCell) -> Channel:
    ctl = cell.endpoints()["control"]
    return Channel(*await asyncio.open_connection(ctl["host"], ctl["port"]))


def test_on_state_entries_are_read_and_bad_ones_refused(tmp_path: Path) -> None:
    f = tmp_path / "faults.toml"
    f.write_text(
        '[[fault]]\non_state = "tilt"\ndevice = "ft300"\nhook = "unplug"\ndelay_s = 0.5\n'
        '[[fault]]\non_state = "grasp"\ndevice = "webcam"\nhook = "black"\nevery_entry = true\n'
    )
    assert load_faults(f) == [
        Fault("ft300", "unplug", on_state="tilt", delay_s=0.5),
        Fault("webcam", "black", on_state="grasp", every_entry=True),
    ]
    for text, msg in [
        (
            'on_state = "tilted"\n',
            r"key 'on_state' = 'tilted': a state of the executive, one of "
            r"locate_part, grasp, .*tuck, release, verify, idle, done, aborted, fault, "
            r"unverified, retry",
        ),
        ('on_state = "tilt"\nat_s = 1\n', "exactly one of 'at_s', 'on' or 'on_state'"),
        ("at_s = 1\nevery_entry = true\n", "'every_entry' needs 'on_state'"),
        ('on_state = "tilt"\nevery_entry = 1\n', "key 'every_entry' = 1: true or false"),
        ('on_state = "tilt"\ndelay_s = -2\n', "key 'delay_s' = -2"),
    ]:
        f.write_text(f'[[fault]]\ndevice = "ur"\nhook = "estop"\n{text}')
        with pytest.raises(ConfigError, match=msg):
            load_faults(f)


def test_the_cores_state_names_are_the_executives_machine() -> None:
    states, _ = machine_definition({p: 1.0 for p in PHASES})
    assert sorted(s["name"] for s in states) == sorted(STATES)


async def test_a_states_fault_fires_on_its_first_entry_and_every_entry_on_each() -> None:
    faults = [
        Fault("ft300", "unplug", on_state="tilt"),
        Fault("webcam", "black", on_state="grasp", every_entry=True),
    ]
    cell = SimCell("card", faults=faults, stable_serial_paths=True)
    async with asyncio.timeout(WAIT_S), cell:
        ch = await channel(cell)
        assert (await ch.ask({"state": "locate_part"})) == {"ok": True, "scheduled": []}
        assert (await ch.ask({"state": "grasp"}))["scheduled"] == ["webcam.black"]
        assert cell.webcam.faults.is_black and cell.ft300.port_io.is_open
        cell.webcam.faults.clear()
        for s in ("locate_hole", "approach", "contact_g"):
            await ch.ask({"state": s})
        assert (await ch.ask({"state": "tilt"}))["scheduled"] == ["ft300.unplug"]
        assert not cell.ft300.port_io.is_open
        path = cell.endpoints()["ft300"]["port"]
        cell.ft300.replug()
        assert cell.endpoints()["ft300"]["port"] == path == cell.ft300.port_io.path
        # The run faults, is retried from the start: tilt's fault does not fire again, the
        # every_entry one does.
        replies = [await ch.ask({"state": s}) for s in ("fault", "retry", "locate_part", "grasp")]
        assert replies[-1]["scheduled"] == ["webcam.black"] and cell.webcam.faults.is_black
        for s in ("locate_hole", "approach", "contact_g"):
            await ch.ask({"state": s})
        assert (await ch.ask({"state": "tilt"}))["scheduled"] == []
        assert cell.ft300.port_io.is_open
        fired = (await ch.ask({"cmd": "fired"}))["fired"]
        assert [(f["device"], f["hook"], f["state"]) for f in fired] == [
            ("webcam", "black", "grasp"),
            ("ft300", "unplug", "tilt"),
            ("webcam", "black", "grasp"),
        ]
        assert fired[0]["t"] < fired[1]["t"] < fired[2]["t"]
        state = await ch.ask({"cmd": "state"})
        assert state["state"] == "tilt" and [e[0] for e in state["entries"]][:3] == [
            "locate_part",
            "grasp",
            "locate_hole",
        ]


async def test_a_delayed_state_fault_fires_after_its_delay() -> None:
    faults = [Fault("webcam", "stall", on_state="approach", delay_s=0.2)]
    async with asyncio.timeout(WAIT_S), SimCell("card", faults=faults) as cell:
        ch = await channel(cell)
        assert (await ch.ask({"state": "approach"}))["scheduled"] == ["webcam.stall"]
        await cell.wait_fired(1)
        assert cell.webcam.faults.stalled and cell.fired[0].state == "approach"


async def test_the_control_channel_lists_and_fires_hooks_and_refuses_bad_requests() -> None:
    async with asyncio.timeout(WAIT_S), SimCell("card") as cell:
        ch = await channel(cell)
        hooks = (await ch.ask({"cmd": "hooks"}))["hooks"]
        assert set(hooks) == {"ur", "gripper", "ft300", "webcam", "world"}
        assert "protective_stop" in hooks["ur"] and "unplug" in hooks["ft300"]
        assert hooks["gripper"] == cell.hooks("gripper")
        r = await ch.ask({"cmd": "fire", "device": "ur", "hook": "protective_stop"})
        assert r["ok"] and r["fired"]["hook"] == "protective_stop"
        assert cell.ur.safety.safety_mode.name == "PROTECTIVE_STOP"
        for req, msg in [
            (b"{not json\n", "not a JSON line"),
            (b"[1, 2]\n", "a request is a JSON object"),
            ({"state": "lunch"}, "state 'lunch': a state of the executive, one of locate_part"),
            ({"state": 3}, "a state name"),
            ({"cmd": "dance"}, "cmd 'dance': one of hooks, fire, fired, state, world"),
            ({"cmd": "fire", "device": "arm", "hook": "x"}, "key 'device' = 'arm'"),
            ({"cmd": "fire", "device": "ur", "hook": "fly"}, "ur.fly: no such hook; ur has: "),
            (
                {"cmd": "fire", "device": "ur", "hook": "drop", "args": {"interface": "usb"}},
                "bad hook arguments: unknown interface 'usb'",
            ),
            (
                {"cmd": "fire", "device": "ur", "hook": "estop", "args": {"hard": 1}},
                "bad hook arguments: .*unexpected keyword",
            ),
        ]:
            reply = await ch.ask(req)
            assert reply["ok"] is False, req
            assert re.search(msg, reply["error"]), (req, reply)
        # The channel still answers after every refusal.
        world = (await ch.ask({"cmd": "world"}))["world"]
        assert world["part_grasped"] is False and world["opening_mm"] > 50


async def test_the_executives_relay_sends_every_state_it_enters(tmp_path: Path) -> None:
    faults = [Fault("webcam", "black", on_state="contact_g")]
    async with asyncio.timeout(WAIT_S), SimCell("card", faults=faults) as cell:
        cfg_path = tmp_path / "cell.toml"
        cfg_path.write_text(cell.cell_config_toml())
        cfg = load_cell_config(cfg_path)
        assert cfg.sim_control == f"127.0.0.1:{cell.endpoints()['control']['port']}"
        relay = await open_state_relay(cfg.sim_control)
        assert relay is not None
        try:
            relay.write("/executive/phase", {"to": "tilt"})  # another topic: not sent
            for s in ("locate_part", "grasp", "locate_hole", "approach", "contact_g"):
                relay.write("/executive/state", {"from": "x", "to": s, "trigger": "next"})
            await cell.wait_fired(1)
        finally:
            await relay.close()
        assert [e[0] for e in cell.scheduler.entries] == relay.sent
        assert relay.sent[-1] == "contact_g" and cell.fired[0].state == "contact_g"
    assert await open_state_relay(None) is None
    with pytest.raises(ConfigError, match=r"key 'sim_control' = '127\.0\.0\.1:1': no simulated"):
        await open_state_relay("127.0.0.1:1")
    cfg_path.write_text('sim_control = "nowhere"\n')
    with pytest.raises(ConfigError, match="sim_control"):
        load_cell_config(cfg_path)
