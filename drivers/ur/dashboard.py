"""Dashboard server client (29999): one ASCII line per command, one reply line each.

Replies are matched by prefix (spec §4 advises it: exact wording varies between releases); any
other reply is a refusal raised as ``ControllerRefused`` carrying the controller's own text.
Command text is validated so a caller's string cannot smuggle in a second command.
"""

from __future__ import annotations

import asyncio
import contextlib
import re

from sdi_hw.drivers.ur.errors import ControllerRefused, IllegalRequest, LinkLost, ProtocolError
from sdi_hw.drivers.ur.modes import RobotMode

GREETING_PREFIX = "Connected: Universal Robots Dashboard Server"
#: URCL waits up to 10 s for the greeting (the first read after connect can be slow).
GREETING_TIMEOUT_S = 10.0
#: ur_rtde reads each reply with a 2.5 s deadline; 'power on' and 'brake release' reply at once
#: (the action itself takes seconds and is observed through robot mode).
REPLY_TIMEOUT_S = 2.5
MAX_LINE = 4096
_SAFE = re.compile(r"^[ -~]*$")

#: The names ``robotmode`` answers (those of RTDE's ``robot_mode``).
ROBOT_MODES: tuple[str, ...] = tuple(m.name for m in RobotMode)


class DashboardClient:
    """Async client; one command at a time (a lock keeps replies paired with commands)."""

    def __init__(self, host: str, port: int = 29999, connect_timeout_s: float = 5.0) -> None:
        self.host, self.port = host, port
        self.connect_timeout_s = connect_timeout_s
        self.greeting = ""
        self._reader: asyncio.StreamReader | None = None
        self._writer: asyncio.StreamWriter | None = None
        self._lock = asyncio.Lock()

    async def connect(self) -> None:
        try:
            async with asyncio.timeout(self.connect_timeout_s):
                self._reader, self._writer = await asyncio.open_connection(
                    self.host, self.port, limit=MAX_LINE
                )
        except (OSError, TimeoutError) as exc:
            raise LinkLost(f"dashboard connect to {self.host}:{self.port} failed: {exc}") from exc
        self.greeting = await self._read_line(GREETING_TIMEOUT_S)
        if not self.greeting.startswith(GREETING_PREFIX):
            await self.close()
            raise ProtocolError(f"unexpected dashboard greeting: {self.greeting!r}")

    async def close(self) -> None:
        writer, self._writer, self._reader = self._writer, None, None
        if writer is not None:
            writer.close()
            with contextlib.suppress(OSError, ConnectionError):
                await writer.wait_closed()

    @property
    def connected(self) -> bool:
        return self._writer is not None and not self._writer.is_closing()

    async def __aenter__(self) -> DashboardClient:
        await self.connect()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    async def _read_line(self, timeout_s: float) -> str:
        assert self._reader is not None
        try:
            async with asyncio.timeout(timeout_s):
                raw = await self._reader.readline()
        except TimeoutError:
            raise LinkLost(f"no dashboard reply within {timeout_s} s") from None
        except (ValueError, asyncio.LimitOverrunError):
            raise ProtocolError(f"dashboard line longer than {MAX_LINE} bytes") from None
        except OSError as exc:
            raise LinkLost(f"dashboard connection failed: {exc}") from exc
        if not raw.endswith(b"\n"):
            raise LinkLost("dashboard connection closed")
        return raw.decode("utf-8", "replace").rstrip("\r\n")

    async def command(self, text: str) -> str:
        """Send one command line, return the reply line."""
        if not _SAFE.fullmatch(text) or not text.strip():
            raise IllegalRequest(f"dashboard command must be one printable line: {text!r}")
        if self._writer is None:
            raise LinkLost("dashboard is not connected")
        async with self._lock:
            try:
                self._writer.write(text.encode("ascii") + b"\n")
                return await self._read_line(REPLY_TIMEOUT_S)
            except LinkLost:
                await self.close()  # a reply may still be in flight: never reuse this link
                raise

    async def _expect(self, text: str, *prefixes: str) -> str:
        reply = await self.command(text)
        if not any(reply.lower().startswith(p.lower()) for p in prefixes):
            raise ControllerRefused(f"dashboard refused {text!r}: {reply}")
        return reply

    # --- commands -------------------------------------------------------------------------

    async def power_on(self) -> None:
        await self._expect("power on", "Powering on")

    async def power_off(self) -> None:
        await self._expect("power off", "Powering off")

    async def brake_release(self) -> None:
        await self._expect("brake release", "Brake releasing")

    async def unlock_protective_stop(self) -> None:
        await self._expect("unlock protective stop", "Protective stop releasing")

    async def close_safety_popup(self) -> None:
        await self._expect("close safety popup", "closing safety popup")

    async def play(self) -> None:
        await self._expect("play", "Starting program")

    async def stop(self) -> None:
        await self._expect("stop", "Stopped")

    async def pause(self) -> None:
        await self._expect("pause", "Pausing program")

    async def robot_mode(self) -> str:
        reply = await self._expect("robotmode", "Robotmode:")
        return reply.split(":", 1)[1].strip()

    async def safety_status(self) -> str:
        """``safetystatus`` (5.4+), falling back to ``safetymode`` on older controllers."""
        reply = await self.command("safetystatus")
        if reply.lower().startswith("safetystatus:"):
            return reply.split(":", 1)[1].strip()
        reply = await self._expect("safetymode", "Safetymode:")
        return reply.split(":", 1)[1].strip()

    async def program_state(self) -> tuple[str, str]:
        """(STOPPED | PLAYING | PAUSED, program name)."""
        reply = await self.command("programState")
        state, _, name = reply.partition(" ")
        if state not in ("STOPPED", "PLAYING", "PAUSED"):
            raise ControllerRefused(f"dashboard refused 'programState': {reply}")
        return state, name

    async def running(self) -> bool:
        reply = await self._expect("running", "Program running:")
        return reply.split(":", 1)[1].strip().lower() == "true"

    async def is_in_remote_control(self) -> bool:
        reply = await self.command("is in remote control")
        if reply.strip().lower() not in ("true", "false"):
            raise ControllerRefused(f"dashboard refused 'is in remote control': {reply}")
        return reply.strip().lower() == "true"

    async def polyscope_version(self) -> str:
        return await self._expect("PolyscopeVersion", "URSoftware")

    async def robot_model(self) -> str:
        """``get robot model`` (3.12/5.6+): the arm without its series (``UR10`` on a UR10e).

        ``ControllerRefused`` on older software, which does not know the command."""
        return (await self._expect("get robot model", "UR")).strip()

    async def serial_number(self) -> str:
        """``get serial number`` (3.12/5.6+): the arm's serial number, digits."""
        reply = (await self.command("get serial number")).strip()
        if not reply.isdigit():
            raise ControllerRefused(f"dashboard refused 'get serial number': {reply}")
        return reply

    async def popup(self, text: str) -> None:
        await self._expect(f"popup {text}", "showing popup")

    async def add_to_log(self, text: str) -> None:
        await self._expect(f"addToLog {text}", "Added log message")
