"""The simulated cell's control channel: JSON lines over a loopback TCP socket, through which a
run relays the executive's state changes (so that faults keyed to a state fire on its entry)
and a test or bench drives the fault hooks live. A real cell has no such endpoint.

One request a line, one reply a line (``{"ok": true, ...}`` or ``{"ok": false, "error": ...}``):

- ``{"state": "tilt"}``: the executive entered ``tilt``; its ``on_state`` faults are scheduled
  (reply ``"scheduled": ["ft300.unplug", ...]``).
- ``{"cmd": "hooks"}``: every device's fault hooks (``"hooks": {"ur": [...], ...}``).
- ``{"cmd": "fire", "device": "ft300", "hook": "unplug", "args": {}}``: call a hook now
  (``"fired": {"device", "hook", "args", "at_s", "t", "state"}``; ``t`` is monotonic).
- ``{"cmd": "fired"}``: every hook called so far, scheduled or live (``"fired": [...]``).
- ``{"cmd": "state"}``: the state last relayed and every entry (``"entries": [[name, t], ...]``).
- ``{"cmd": "world"}``: the world's ground truth now (``"world": {"part_grasped", ...}``).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from typing import Any, Protocol

from sdi_hw.errors import SdiError
from sdi_hw.fakes.faults import FaultScheduler, parse_fault

#: The longest request line accepted (bytes); a longer one ends the connection with an error.
MAX_LINE = 64 * 1024
HOST = "127.0.0.1"


class HookTable(Protocol):
    """What the channel needs of the cell besides its scheduler: the hooks per device and the
    world's ground truth."""

    def hooks(self, device: str) -> list[str]: ...
    def world_flags(self) -> dict[str, Any]: ...


class ControlServer:
    """The control channel of one simulated cell, on ``HOST`` and an OS-chosen port."""

    def __init__(self, scheduler: FaultScheduler, cell: HookTable, devices: tuple[str, ...]):
        self.scheduler = scheduler
        self.cell = cell
        self.devices = devices
        self._server: asyncio.Server | None = None
        self._clients: set[asyncio.StreamWriter] = set()
        self.port = 0

    async def start(self) -> int:
        self._server = await asyncio.start_server(self._serve, HOST, 0, limit=MAX_LINE)
        self.port = int(self._server.sockets[0].getsockname()[1])
        return self.port

    async def stop(self) -> None:
        if self._server is None:
            return
        self._server.close()
        for w in list(self._clients):
            w.close()
        with contextlib.suppress(Exception):
            await self._server.wait_closed()
        self._server = None

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self._clients.add(writer)
        try:
            while True:
                try:
                    line = await reader.readline()
                except (asyncio.LimitOverrunError, ValueError):
                    writer.write(_line({"ok": False, "error": f"line over {MAX_LINE} bytes"}))
                    break
                if not line:
                    break
                writer.write(_line(self.handle(line)))
                await writer.drain()
        except ConnectionError:
            pass
        finally:
            self._clients.discard(writer)
            writer.close()

    def handle(self, line: bytes) -> dict[str, Any]:
        """One request line → its reply (never raises)."""
        try:
            req = json.loads(line)
        except (ValueError, UnicodeDecodeError) as exc:
            return {"ok": False, "error": f"not a JSON line: {exc}"}
        if not isinstance(req, dict):
            return {"ok": False, "error": "a request is a JSON object"}
        try:
            return {"ok": True, **self._dispatch(req)}
        except SdiError as exc:
            return {"ok": False, "error": str(exc)}
        except (TypeError, ValueError) as exc:  # a hook's arguments it does not take
            return {"ok": False, "error": f"bad hook arguments: {exc}"}

    def _dispatch(self, req: dict[str, Any]) -> dict[str, Any]:
        sch = self.scheduler
        if "state" in req:
            state = req["state"]
            if not isinstance(state, str):
                return {"ok": False, "error": f"state {state!r}: a state name"}
            return {"scheduled": [f.name for f in sch.state_entered(state)]}
        cmd = req.get("cmd")
        if cmd == "hooks":
            return {"hooks": {d: self.cell.hooks(d) for d in self.devices}}
        if cmd == "fired":
            return {"fired": sch.fired_json()}
        if cmd == "world":
            return {"world": self.cell.world_flags()}
        if cmd == "state":
            return {"state": sch.state, "entries": [list(e) for e in sch.entries]}
        if cmd == "fire":
            body = {k: v for k, v in req.items() if k != "cmd"}
            fault = parse_fault({**body, "at_s": 0.0}, "fire")
            if fault.hook not in self.cell.hooks(fault.device):
                hooks = ", ".join(self.cell.hooks(fault.device))
                return {
                    "ok": False,
                    "error": f"{fault.name}: no such hook; {fault.device} has: {hooks}",
                }
            sch.fire(fault)
            return {"fired": sch.fired_json()[-1]}
        return {"ok": False, "error": f"cmd {cmd!r}: one of hooks, fire, fired, state, world"}


def _line(obj: dict[str, Any]) -> bytes:
    return json.dumps(obj).encode() + b"\n"
