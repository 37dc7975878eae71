"""Dashboard server (TCP 29999): one ASCII line in, one reply line out (spec §4)."""

from __future__ import annotations

import asyncio
import time

from sdi_hw.fakes.ur.listener import TcpListener
from sdi_hw.fakes.ur.modes import RobotMode, RuntimeState, SafetyMode, mode_name
from sdi_hw.fakes.ur.ports import DashboardTarget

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

#: ``programState`` names: a program is PLAYING, PAUSED, or else STOPPED (spec §4).
_PROGRAM_STATES: dict[int, str] = {RuntimeState.PLAYING: "PLAYING", RuntimeState.PAUSED: "PAUSED"}


def reply(ctrl: DashboardTarget, line: str) -> str:
    """The controller's answer to one dashboard command line."""
    safety, programs = ctrl.safety, ctrl.programs
    cmd = line.strip()
    low = cmd.lower()
    base = "load" if low.startswith("load ") else low
    if base in REMOTE_ONLY and not ctrl.remote_control:
        return NOT_REMOTE
    if low == "power on":
        safety.power_on()
        return "Powering on"
    if low == "power off":
        safety.power_off()
        return "Powering off"
    if low == "brake release":
        safety.brake_release()
        return "Brake releasing"
    if low == "unlock protective stop":
        if (
            safety.safety_mode == SafetyMode.PROTECTIVE_STOP
            and time.monotonic() - safety.pstop_time < safety.unlock_delay_s
        ):
            return UNLOCK_TOO_EARLY
        safety.unlock_protective_stop()
        return "Protective stop releasing"
    if low == "close safety popup":
        return "closing safety popup"
    if low == "close popup":
        return "closing popup"
    if low.startswith("popup "):
        return "showing popup"
    if low == "robotmode":
        return f"Robotmode: {mode_name(RobotMode, safety.robot_mode, 'UNKNOWN')}"
    if low == "safetymode":
        return f"Safetymode: {_safety_name(safety.safety_mode)}"
    if low == "safetystatus":
        return f"Safetystatus: {_safety_name(safety.safety_mode)}"
    if low == "programstate":
        state = _PROGRAM_STATES.get(programs.runtime_state, "STOPPED")
        return f"{state} {programs.program_name or '<unnamed>'}"
    if low == "running":
        running = programs.runtime_state == RuntimeState.PLAYING
        return f"Program running: {'true' if running else 'false'}"
    if low == "play":
        return "Starting program" if programs.play() else "Failed to execute: play"
    if low == "pause":
        return "Pausing program" if programs.pause() else "Failed to execute: pause"
    if low == "stop":
        return "Stopped" if programs.stop_program("dashboard") else "Failed to execute: stop"
    if base == "load":
        return f"File not found: {cmd[5:].strip()}"
    if low == "get loaded program":
        return "No program loaded"
    if low == "isprogramsaved":
        return f"true {programs.program_name or '<unnamed>'}"
    if low == "restart safety":
        safety.restart_safety()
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


def _safety_name(mode: int) -> str:
    return mode_name(SafetyMode, mode, "UNDEFINED_SAFETY_MODE")


class DashboardServer(TcpListener):
    """Port 29999: one command line in, one reply line out."""

    def __init__(self, target: DashboardTarget) -> None:
        super().__init__()
        self.target = target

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
                answer = reply(self.target, text)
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
