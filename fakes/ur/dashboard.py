"""Dashboard server (TCP 29999): one ASCII line in, one reply line out (spec §4)."""

from __future__ import annotations

import asyncio
import time
from typing import TYPE_CHECKING

from sdi_hw.fakes.ur.listener import TcpListener

if TYPE_CHECKING:
    from sdi_hw.fakes.ur.controller import FakeURController

GREETING = "Connected: Universal Robots Dashboard Server"
NOT_REMOTE = (
    "Command is not allowed due to safety reasons, please switch robot to Remote Control mode "
    "and reconnect to port 29999"
)
UNLOCK_TOO_EARLY = (
    "Cannot unlock protective stop until 5s after occurrence. "
    "Always inspect cause of protective stop before unlocking"
)
REMOTE_ONLY = frozenset(
    {
        "power on",
        "power off",
        "brake release",
        "unlock protective stop",
        "play",
        "pause",
        "stop",
        "restart safety",
        "load",
        "shutdown",
    }
)

ROBOT_MODES = {
    -1: "NO_CONTROLLER",
    0: "DISCONNECTED",
    1: "CONFIRM_SAFETY",
    2: "BOOTING",
    3: "POWER_OFF",
    4: "POWER_ON",
    5: "IDLE",
    6: "BACKDRIVE",
    7: "RUNNING",
    8: "UPDATING_FIRMWARE",
}
SAFETY_MODES = {
    1: "NORMAL",
    2: "REDUCED",
    3: "PROTECTIVE_STOP",
    4: "RECOVERY",
    5: "SAFEGUARD_STOP",
    6: "SYSTEM_EMERGENCY_STOP",
    7: "ROBOT_EMERGENCY_STOP",
    8: "VIOLATION",
    9: "FAULT",
    10: "VALIDATE_JOINT_ID",
    11: "UNDEFINED_SAFETY_MODE",
    12: "AUTOMATIC_MODE_SAFEGUARD_STOP",
    13: "SYSTEM_THREE_POSITION_ENABLING_STOP",
}


def reply(ctrl: FakeURController, line: str) -> str:
    """The controller's answer to one dashboard command line."""
    cmd = line.strip()
    low = cmd.lower()
    base = "load" if low.startswith("load ") else low
    if base in REMOTE_ONLY and not ctrl.remote_control:
        return NOT_REMOTE
    if low == "power on":
        ctrl.power_on()
        return "Powering on"
    if low == "power off":
        ctrl.power_off()
        return "Powering off"
    if low == "brake release":
        ctrl.brake_release()
        return "Brake releasing"
    if low == "unlock protective stop":
        if ctrl.safety_mode == 3 and time.monotonic() - ctrl.pstop_time < ctrl.unlock_delay_s:
            return UNLOCK_TOO_EARLY
        ctrl.unlock_protective_stop()
        return "Protective stop releasing"
    if low == "close safety popup":
        return "closing safety popup"
    if low == "close popup":
        return "closing popup"
    if low.startswith("popup "):
        return "showing popup"
    if low == "robotmode":
        return f"Robotmode: {ROBOT_MODES.get(ctrl.robot_mode, 'UNKNOWN')}"
    if low == "safetymode":
        return f"Safetymode: {SAFETY_MODES.get(ctrl.safety_mode, 'UNDEFINED_SAFETY_MODE')}"
    if low == "safetystatus":
        return f"Safetystatus: {SAFETY_MODES.get(ctrl.safety_mode, 'UNDEFINED_SAFETY_MODE')}"
    if low == "programstate":
        state = {2: "PLAYING", 4: "PAUSED"}.get(ctrl.runtime_state, "STOPPED")
        return f"{state} {ctrl.program_name or '<unnamed>'}"
    if low == "running":
        return f"Program running: {'true' if ctrl.runtime_state == 2 else 'false'}"
    if low == "play":
        return "Starting program" if ctrl.play() else "Failed to execute: play"
    if low == "pause":
        return "Pausing program" if ctrl.pause() else "Failed to execute: pause"
    if low == "stop":
        return "Stopped" if ctrl.stop_program("dashboard") else "Failed to execute: stop"
    if base == "load":
        return f"File not found: {cmd[5:].strip()}"
    if low == "get loaded program":
        return "No program loaded"
    if low == "isprogramsaved":
        return f"true {ctrl.program_name or '<unnamed>'}"
    if low == "restart safety":
        ctrl.restart_safety()
        return "Restarting safety"
    if low == "is in remote control":
        return "true" if ctrl.remote_control else "false"
    if low == "polyscopeversion":
        return f"URSoftware {ctrl.version_text} ({ctrl.build_date})"
    if low == "version":
        return ctrl.version_text
    if low == "get serial number":
        return "20185500001"
    if low == "get robot model":
        return "UR10"
    if low.startswith("addtolog "):
        return "Added log message"
    if low == "shutdown":
        return "Shutting down"
    if low == "quit":
        return "Disconnected"
    return f"could not understand: '{cmd}'"


class DashboardServer(TcpListener):
    """Port 29999: one command line in, one reply line out."""

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        self.tasks.add(task)
        self.writers.add(writer)
        try:
            writer.write((GREETING + "\n").encode())
            while True:
                line = await reader.readline()
                if not line:
                    break
                text = line.decode("utf-8", "replace")
                answer = reply(self.ctrl, text)
                stall = self.stalled_until - time.monotonic()
                if stall > 0:  # fault hook: the controller answers late
                    await asyncio.sleep(stall)
                if self.corrupt:  # fault hook: a reply line that is not text
                    self.corrupt = False
                    writer.write(b"\xff\xfe\x00\n")
                    continue
                writer.write((answer + "\n").encode())
                await writer.drain()
                if text.strip().lower() == "quit":
                    break
        except (ConnectionError, asyncio.CancelledError):
            pass
        finally:
            self.writers.discard(writer)
            writer.close()
            self.tasks.discard(task)
