"""Dashboard server (TCP 29999): one ASCII line in, one reply line out (spec §4).

The replies are UR's documented wording (the CB3 and e-Series dashboard pages; URCL's
``dashboard_client_implementation_g5.cpp`` matches the same strings), and a command the
controller's software does not have yet is not understood, as on a real one: the version each
command came in is URCL's table (``SINCE``). Remote Control mode exists on e-Series only.
"""

from __future__ import annotations

import asyncio
import time

from sdi_hw.fakes.ur.listener import TcpListener
from sdi_hw.fakes.ur.modes import RobotMode, RuntimeState, SafetyMode, mode_name
from sdi_hw.fakes.ur.ports import DashboardTarget
from sdi_hw.fakes.ur.versions import Version, has_feature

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

#: Commands that came later: (first CB3 version, first e-Series version); ``None`` = never on
#: that series (URCL's ``dashboard_client_implementation_g5.cpp`` table).
SINCE: dict[str, tuple[Version | None, Version | None]] = {
    "restart safety": ((3, 7, 0, 0), (5, 1, 0, 0)),
    "safetystatus": (None, (5, 4, 0, 0)),
    "is in remote control": (None, (5, 6, 0, 0)),
    "get serial number": ((3, 12, 0, 0), (5, 6, 0, 0)),
    "get robot model": ((3, 12, 0, 0), (5, 6, 0, 0)),
    "version": (None, (5, 0, 0, 0)),
    "setuserrole": ((3, 1, 0, 0), None),
}
#: The user roles ``setUserRole`` takes (CB3).
USER_ROLES = ("programmer", "operator", "none", "locked", "restricted")

#: ``programState`` names: a program is PLAYING, PAUSED, or else STOPPED (spec §4).
_PROGRAM_STATES: dict[int, str] = {RuntimeState.PLAYING: "PLAYING", RuntimeState.PAUSED: "PAUSED"}


def reply(ctrl: DashboardTarget, line: str) -> str:
    """The controller's answer to one dashboard command line."""
    safety, programs = ctrl.safety, ctrl.programs
    cmd = line.strip()
    low = cmd.lower()
    base = low.split(" ", 1)[0] if low.startswith(("load ", "setuserrole ")) else low
    since = SINCE.get(base)
    if since is not None and not has_feature(ctrl.version, *since):
        return f"could not understand: '{cmd}'"
    e_series = ctrl.version[0] >= 5
    if base in REMOTE_ONLY and e_series and not ctrl.remote_control:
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
        return ctrl.model.serial_number
    if low == "get robot model":
        return ctrl.model.type_name  # UR10 for a UR10e: the series is the software's
    role = low.partition(" ")[2].strip()
    if base == "setuserrole" and role in USER_ROLES:
        return f"Setting user role: {role}"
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
