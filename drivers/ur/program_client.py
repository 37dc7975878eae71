"""The control program as a command mailbox: its upload, its heartbeat, commands and outcomes.

``control.script`` is uploaded over the secondary interface with a fresh session token; it
reads one command per data package from the RTDE input registers and answers through the
output registers (``mailbox``). ``ProgramClient`` writes commands without an await between
the caller's decision and the socket, waits on the echoed sequence numbers (checking every
state for a stop or fault on the way), feeds the program's watchdog with a heartbeat task, and
collects the script errors the secondary interface reports.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import random
from collections.abc import Callable

from sdi_hw.config.ur import URConfig
from sdi_hw.drivers.ur import mailbox as mb
from sdi_hw.drivers.ur import script
from sdi_hw.drivers.ur.errors import (
    CommandPreempted,
    CommandTimeout,
    ControllerRefused,
    LinkLost,
    ProgramStopped,
    ProtectiveStop,
    ScriptRefused,
    URError,
    WatchdogTripped,
)
from sdi_hw.drivers.ur.modes import RuntimeState
from sdi_hw.drivers.ur.primary import (
    ErrorCodeMessage,
    PrimaryClient,
    RobotMessage,
    RuntimeExceptionMessage,
)
from sdi_hw.drivers.ur.rtde.client import RTDEClient
from sdi_hw.drivers.ur.rtde.state import RTDEState
from sdi_hw.drivers.ur.safety import SafetyMonitor

log = logging.getLogger(__name__)

#: Waiting for the freshly uploaded program to report its session token (ur_rtde: 5 s).
PROGRAM_START_TIMEOUT_S = 5.0
#: A command must be accepted (sequence number echoed) within this long: the program reads the
#: mailbox every cycle, so anything beyond a few cycles means it is not running.
ACK_TIMEOUT_S = 1.0
#: After the program stopped, how long to wait for the secondary interface's reason (the
#: controller sends it in the same cycle; 0.2 s covers a busy PC's scheduling).
SCRIPT_ERROR_GRACE_S = 0.2
#: ERROR_CODE of a script refused in Local mode (spec §3.1).
C210_SCRIPT_REFUSED = 210


def seq_after(a: int, b: int) -> bool:
    """Sequence number ``a`` was issued after ``b`` (both from one ``Sequencer``; wraps)."""
    return a != b and (a - b) % (mb.INT32_MAX - 1) < (mb.INT32_MAX // 2)


def script_error(msg: RobotMessage) -> URError | None:
    """The error a secondary-interface message reports about our script, if any."""
    if isinstance(msg.payload, RuntimeExceptionMessage):
        return msg.payload.error()
    if isinstance(msg.payload, ErrorCodeMessage) and msg.payload.code == C210_SCRIPT_REFUSED:
        return ScriptRefused(
            f"controller refused the script (C{msg.payload.code}: {msg.payload.text}); "
            "is the robot in Remote Control mode?"
        )
    return None


class ProgramClient:
    """Upload, heartbeat and command mailbox of the control program on one controller."""

    def __init__(
        self,
        rtde: RTDEClient,
        secondary: PrimaryClient,
        config: URConfig,
        safety: SafetyMonitor | None = None,
    ) -> None:
        self.rtde = rtde
        self.secondary = secondary
        self.config = config
        #: Told of script errors; says why a protective stop stopped the arm.
        self.safety = safety or SafetyMonitor()
        #: The token of the program upload that runs now (0 = none yet).
        self.session = 0
        self.script_errors: list[URError] = []
        self.heartbeat_task: asyncio.Task[None] | None = None
        self._script_error_seen = asyncio.Event()
        self._seq = mb.Sequencer()
        self._heartbeat = 0

    # --- the program ------------------------------------------------------------------------

    @property
    def cycle_s(self) -> float:
        """The controller cycle: 2 ms on e-Series, 8 ms on CB3."""
        v = self.rtde.controller_version
        return 1.0 / (v.max_frequency_hz if v is not None else 500.0)

    def program_text(self, session: int) -> str:
        """The control program with this connection's settings and session token."""
        c = self.config
        return script.render_control_program(
            {
                "session_token": session,
                "watchdog_cycles": max(1, round(c.watchdog_s / self.cycle_s)),
                "watchdog_decel": c.watchdog_decel_rad_s2,
                "stop_decel": c.stop_accel_m_s2,
            }
        )

    async def upload(self, render: Callable[[int], str] | None = None) -> None:
        """Upload the program (``render(session)``, by default ``program_text``) and wait
        until it runs with our session token."""
        session = random.randint(1, mb.INT32_MAX - 1)
        base = random.randint(1, 1 << 30)
        # The program starts by taking the current sequence number as "already seen".
        self._seq = mb.Sequencer(base)
        self.rtde.write_inputs("command", mb.idle().values(base))
        errors_before = len(self.script_errors)
        if self.secondary.closed.is_set():  # the secondary link dropped since connect
            await self.secondary.connect()
        self.secondary.send_script((render or self.program_text)(session))

        def started(s: RTDEState) -> bool:
            if len(self.script_errors) > errors_before:
                raise self.script_errors[-1]
            return s[mb.SESSION] == session and s["runtime_state"] == RuntimeState.PLAYING

        try:
            await self.rtde.wait_for(started, PROGRAM_START_TIMEOUT_S)
        except TimeoutError:
            raise ProgramStopped(
                f"control program did not start within {PROGRAM_START_TIMEOUT_S} s"
            ) from None
        self.session = session
        log.info("control program running, session %d", session)

    def on_robot_message(self, msg: RobotMessage) -> None:
        """A secondary-interface listener: keeps the script's errors for whoever waits."""
        err = script_error(msg)
        if err is None:
            return
        self.script_errors.append(err)
        self._script_error_seen.set()
        self.safety.on_script_error(err)

    # --- heartbeat ------------------------------------------------------------------------

    @property
    def heartbeat_period_s(self) -> float:
        """Five beats per watchdog period: a single late beat never trips it."""
        return self.config.watchdog_s / 5

    def start_heartbeat(self) -> None:
        self.heartbeat_task = asyncio.create_task(self._heartbeat_loop(), name="ur-heartbeat")

    async def stop_heartbeat(self) -> None:
        task, self.heartbeat_task = self.heartbeat_task, None
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    async def _heartbeat_loop(self) -> None:
        period = self.heartbeat_period_s
        while True:
            self._beat()
            await asyncio.sleep(period)

    def _beat(self) -> None:
        self._heartbeat = (self._heartbeat + 1) % mb.INT32_MAX
        with contextlib.suppress(LinkLost):
            self.rtde.write_inputs("heartbeat", [self._heartbeat])

    # --- the mailbox ----------------------------------------------------------------------

    @property
    def last_seq(self) -> int:
        """The sequence number of the last command sent."""
        return self._seq.last

    def send(self, cmd: mb.Command) -> int:
        """Write a command now (no await between the caller's decision and the wire)."""
        seq = self._seq.next()
        self.rtde.write_inputs("command", cmd.values(seq))
        return seq

    async def ready(self) -> None:
        """Refuse a command when the link is down or the arm/program is not able to run it.

        Just after a reconnect the first state may still be on its way: wait for it briefly.
        """
        if not self.rtde.is_streaming:
            raise LinkLost("RTDE is not streaming (reconnecting?)")
        s = self.rtde.latest
        if s is None:
            try:
                s = await self.rtde.wait_for(lambda _: True, ACK_TIMEOUT_S)
            except TimeoutError:
                raise LinkLost(f"no RTDE state within {ACK_TIMEOUT_S} s") from None
        fault = self.safety.fault(s, self.session)
        if fault is not None:
            raise await self.safety.explained(fault)

    async def command(self, cmd: mb.Command, timeout_s: float) -> RTDEState:
        """Send ``cmd`` once the arm is ready and wait until the program finished it."""
        await self.ready()
        seq = self.send(cmd)
        return await self.wait_seq(seq, timeout_s, done=True)

    async def wait_seq(self, seq: int, timeout_s: float, *, done: bool) -> RTDEState:
        """Wait until the program accepted (``done=False``) or finished ``seq``."""
        errors_before = len(self.script_errors)

        def check(s: RTDEState) -> bool:
            if len(self.script_errors) > errors_before:
                raise self.script_errors[-1]
            ack, fin = s.integer(mb.ACK), s.integer(mb.DONE)
            if fin == seq:
                result = s.integer(mb.RESULT)
                if result == mb.Result.WATCHDOG:
                    raise WatchdogTripped("the heartbeat watchdog stopped this motion")
                if result == mb.Result.REFUSED_TRIPPED:
                    raise WatchdogTripped("command refused: the watchdog is tripped")
                if result == mb.Result.UNKNOWN_CODE:
                    raise ControllerRefused("the control program does not know this command")
                return True
            if not done and ack == seq:
                return True
            if seq_after(ack, seq):
                raise CommandPreempted(f"command {seq} was replaced by command {ack}")
            fault = self.safety.fault(s, self.session)
            if fault is not None:
                raise fault
            return False

        try:
            return await self.rtde.wait_for(check, timeout_s)
        except TimeoutError:
            what = "finished" if done else "accepted"
            raise CommandTimeout(f"command {seq} not {what} within {timeout_s} s") from None
        except ProtectiveStop as stop:  # its reason may trail RTDE too
            raise await self.safety.explained(stop) from None
        except ProgramStopped as stopped:
            # The reason (a runtime exception) comes on the secondary interface, which may
            # trail RTDE by a moment: give it that moment, then report the better error.
            if len(self.script_errors) == errors_before:
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(SCRIPT_ERROR_GRACE_S):
                        while len(self.script_errors) == errors_before:
                            self._script_error_seen.clear()
                            await self._script_error_seen.wait()
            if len(self.script_errors) > errors_before:
                raise self.script_errors[-1] from stopped
            raise
