"""2F-85 / 2F-140 gripper over Modbus RTU (pymodbus asyncio serial client).

Layering: pymodbus does RTU framing and CRC; :mod:`sdi_hw.drivers.robotiq.gripper_codec` turns
registers into typed status and back; this module is the device API (activate, move, stop,
poll, reconnect). One lock keeps exactly one exchange on the line at a time (spec §4).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass
from typing import Literal

from pymodbus import FramerType
from pymodbus.client import AsyncModbusSerialClient
from pymodbus.exceptions import ConnectionException, ModbusException, ModbusIOException

from sdi_hw.config.robotiq import GripperLinkConfig
from sdi_hw.drivers.robotiq.errors import (
    GripperActivationRequired,
    GripperActivationTimeout,
    GripperMoveTimeout,
    RobotiqLinkError,
    RobotiqNoResponse,
    RobotiqProtocolError,
    controller_fault,
)
from sdi_hw.drivers.robotiq.gripper_codec import (
    COMMAND_ADDRESS,
    STATUS_ADDRESS,
    STATUS_COUNT,
    Activation,
    GripperStatus,
    ObjectStatus,
    StrokeMap,
    decode_status,
    encode_command,
    force_byte,
    speed_byte,
)
from sdi_hw.event_loop import cancel_not_swallowed

log = logging.getLogger(__name__)

#: How long after a write the gripper may take to echo gPR (spec §2.7: "allow about 1 s").
ECHO_TIMEOUT_S = 1.0
#: How long a reset may take to show gSTA = 0 (one control cycle is 5 ms; generous).
RESET_TIMEOUT_S = 0.5
#: Pause between reopen attempts after the link is lost (a USB adapter re-enumerates in ~0.1 s).
REOPEN_INTERVAL_S = 0.05
#: Faults that stop a move or an activation at once (the minor 0x09 and priority 0x05 pass).
TOLERATED_FAULTS = frozenset({0x00, 0x05, 0x09})
#: The Modbus function code of each exchange: RTU has no transaction id, and pymodbus pairs
#: whatever arrives with the request outstanding, so a late reply to an earlier request (a
#: timeout on a loaded host) is told apart by its function code.
FUNCTION_CODES = {
    "read_input_registers": 0x04,
    "write_registers": 0x10,
    "readwrite_registers": 0x17,
}

Outcome = Literal["reached", "object_closing", "object_opening", "stopped", "moving"]


@dataclass(frozen=True)
class MoveResult:
    """What a move ended with."""

    outcome: Outcome
    position_count: int
    width_mm: float
    current_ma: float
    status: GripperStatus

    @property
    def object_detected(self) -> bool:
        return self.outcome in ("object_closing", "object_opening")


class Gripper:
    """A 2F gripper on one serial port (115200 8N1, device id 9 by default)."""

    def __init__(self, config: GripperLinkConfig) -> None:
        self.config = config
        self.model = config.model_spec
        self.stroke = StrokeMap.for_model(self.model, config.stroke_calibration)
        self._client: AsyncModbusSerialClient | None = None
        self._lock = asyncio.Lock()
        self._last_command: list[int] | None = None
        self._stop_requested = asyncio.Event()
        self.last_status: GripperStatus | None = None
        #: ``time.monotonic()`` when ``last_status`` came in (None before the first reply).
        self.last_status_at: float | None = None
        self.reconnects = 0
        #: Status reads that came back well framed but of the wrong length (then retried).
        self.short_replies = 0
        #: Late replies to an earlier request, let go (the exchange asked again).
        self.stale_replies = 0

    # --- link ---------------------------------------------------------------------------
    async def connect(self) -> None:
        """Open the port; raises RobotiqLinkError if it cannot be opened."""
        c = self.config
        client = AsyncModbusSerialClient(
            c.port,
            framer=FramerType.RTU,
            baudrate=c.baudrate,
            bytesize=8,
            parity="N",
            stopbits=1,
            timeout=c.timeout_s,
            retries=c.retries,
            reconnect_delay=0,  # we reconnect ourselves, so no background task lingers
        )
        if not await client.connect():
            client.close()
            raise RobotiqLinkError(f"cannot open gripper port {c.port}")
        self._client = client

    async def close(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None

    async def __aenter__(self) -> Gripper:
        await self.connect()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    @property
    def connected(self) -> bool:
        return self._client is not None and self._client.connected

    async def _reopen(self) -> None:
        """Reopen the same path until it works or reconnect_timeout_s runs out."""
        await self.close()
        deadline = time.monotonic() + self.config.reconnect_timeout_s
        while True:
            try:
                await self.connect()
            except RobotiqLinkError:
                if time.monotonic() > deadline:
                    raise RobotiqLinkError(
                        f"gripper port {self.config.port} did not come back within "
                        f"{self.config.reconnect_timeout_s} s"
                    ) from None
                await asyncio.sleep(REOPEN_INTERVAL_S)
            else:
                self.reconnects += 1
                log.info("gripper link re-established on %s", self.config.port)
                return

    async def _exchange(self, fn_name: str, *args, **kwargs):
        """One request/reply under the lock. A late reply to an earlier request (another
        function code) is let go; the line is left quiet for one ``timeout_s`` (the other late
        replies of a timed-out exchange, and this request's own, arrive with no request
        outstanding and pymodbus drops them) and the request sent again, up to ``retries``
        times."""
        async with self._lock:
            for _ in range(self.config.retries + 1):
                reply = await self._send(fn_name, *args, **kwargs)
                if reply.function_code & 0x7F == FUNCTION_CODES[fn_name]:
                    break
                self.stale_replies += 1
                log.warning(
                    "gripper: a late reply (function %#04x) came for %s, asking again",
                    reply.function_code,
                    fn_name,
                )
                await asyncio.sleep(self.config.timeout_s)
            else:
                raise RobotiqProtocolError(
                    f"{fn_name}: only late replies to earlier requests in "
                    f"{self.config.retries + 1} tries"
                )
            if reply.isError():
                raise RobotiqProtocolError(
                    f"gripper answered {fn_name} with Modbus exception "
                    f"{getattr(reply, 'exception_code', '?')}"
                )
            return reply

    async def _send(self, fn_name: str, *args, **kwargs):
        """One request and the reply pymodbus pairs with it; reopens the port once if the
        link was lost (the caller holds the lock)."""
        for attempt in (0, 1):
            if not self.connected:
                await self._reopen()
            assert self._client is not None
            try:
                with cancel_not_swallowed():  # pymodbus's wait_for may drop a cancellation
                    reply = await getattr(self._client, fn_name)(
                        *args, device_id=self.config.device_id, **kwargs
                    )
            except ConnectionException as exc:
                if attempt:
                    raise RobotiqLinkError(f"gripper link lost: {exc}") from exc
                continue
            except ModbusIOException as exc:
                if not self.connected and not attempt:
                    continue
                raise RobotiqNoResponse(
                    f"gripper did not answer {fn_name} on {self.config.port} "
                    f"({self.config.retries + 1} tries of {self.config.timeout_s} s)"
                ) from exc
            except ModbusException as exc:
                raise RobotiqProtocolError(f"{fn_name}: {exc}") from exc
            return reply
        raise RobotiqLinkError("unreachable")  # pragma: no cover

    # --- raw register access ----------------------------------------------------------
    async def read_status(self) -> GripperStatus:
        """One FC04 read of the three status registers. A well-framed reply of the wrong
        length (seen once in 160 trials on a loaded host: 0 registers) is retried like a CRC
        error, up to ``retries`` more times: the read changes nothing on the gripper."""
        for _attempt in range(self.config.retries + 1):
            reply = await self._exchange("read_input_registers", STATUS_ADDRESS, count=STATUS_COUNT)
            if len(reply.registers) == STATUS_COUNT:
                break
            self.short_replies += 1
            log.warning(
                "gripper status read returned %d registers, asking again", len(reply.registers)
            )
        else:
            raise RobotiqProtocolError(
                f"status read returned {len(reply.registers)} registers "
                f"({self.config.retries + 1} tries)"
            )
        return self._got(decode_status(reply.registers))

    def _got(self, status: GripperStatus) -> GripperStatus:
        self.last_status, self.last_status_at = status, time.monotonic()
        return status

    def status_age_s(self) -> float:
        """Seconds since the last status reply (inf before the first): how long the gripper
        has not been heard (``sdi_hw.executive.health`` polls it when otherwise idle)."""
        at = self.last_status_at
        return float("inf") if at is None else time.monotonic() - at

    async def write_command(self, registers: list[int]) -> None:
        """One FC16 write of the command registers at 1000."""
        reply = await self._exchange("write_registers", COMMAND_ADDRESS, registers)
        if (reply.address, reply.count) != (COMMAND_ADDRESS, len(registers)):
            raise RobotiqProtocolError(
                f"write echo {reply.address}/{reply.count} != {COMMAND_ADDRESS}/{len(registers)}"
            )
        self._last_command = list(registers)

    async def write_and_read(self, registers: list[int]) -> GripperStatus:
        """One FC23 exchange: write the command, then read the status after one cycle."""
        reply = await self._exchange(
            "readwrite_registers",
            read_address=STATUS_ADDRESS,
            read_count=STATUS_COUNT,
            write_address=COMMAND_ADDRESS,
            values=registers,
        )
        self._last_command = list(registers)
        return self._got(decode_status(reply.registers))

    # --- device API ---------------------------------------------------------------------
    async def status_stream(self, hz: float | None = None) -> AsyncIterator[GripperStatus]:
        """Poll the status at ``hz`` (default poll_hz) on a steady schedule; yields each one."""
        period = 1.0 / (hz or self.config.poll_hz)
        next_t = time.monotonic()
        while True:
            yield await self.read_status()
            next_t += period
            delay = next_t - time.monotonic()
            if delay < -period:  # fell behind (slow link): restart the schedule
                next_t = time.monotonic()
            await asyncio.sleep(max(delay, 0.0))

    async def _poll(
        self, done: Callable[[GripperStatus], bool], timeout_s: float, *, faults: bool = True
    ) -> GripperStatus | None:
        """Read the status at poll_hz until ``done(status)``; None after ``timeout_s``.

        Deadline checks, not ``asyncio.timeout``: pymodbus waits with ``asyncio.wait_for``,
        which on Python 3.11 can swallow an outer cancellation when the reply lands in the
        same loop pass, so a timeout around a tight poll loop may never fire.
        """
        deadline = time.monotonic() + timeout_s
        period = 1.0 / self.config.poll_hz
        while True:
            status = await self.read_status()
            if faults:
                self._raise_fault(status)
            if done(status):
                return status
            if time.monotonic() >= deadline:
                return None
            await asyncio.sleep(period)

    async def reset(self) -> GripperStatus:
        """rACT = 0: the gripper stops, forgets activation and clears faults."""
        await self.write_command(encode_command(act=False))
        status = await self._poll(
            lambda s: s.gACT == 0 and s.gSTA == Activation.RESET, RESET_TIMEOUT_S, faults=False
        )
        if status is None:
            raise RobotiqProtocolError(f"gripper still active {RESET_TIMEOUT_S} s after a reset")
        return status

    async def activate(self, *, force: bool = False) -> GripperStatus:
        """Activate (reset first if there is a fault); skip if already active unless ``force``.

        Activation survives the host going away (spec §2.6), so a gripper that already shows
        gSTA = 3 and no major fault is left alone. Raises GripperActivationTimeout if it is not
        complete within activation_timeout_s, or the typed fault if activation fails.
        """
        status = await self.read_status()
        if status.activated and not status.major_fault and not force:
            return status
        await self.reset()
        await self.write_command(encode_command(act=True))
        timeout = self.config.activation_timeout_s
        done = await self._poll(lambda s: s.activated, timeout)
        if done is None:
            last = self.last_status
            raise GripperActivationTimeout(
                f"activation not complete after {timeout} s "
                f"(gSTA={int(last.gSTA) if last else '?'})"
            )
        return done

    async def clear_fault(self) -> GripperStatus:
        """Clear a latched fault: reset and activate again (rACT 1 → 0 → 1)."""
        return await self.activate(force=True)

    async def move(
        self, width_mm: float, speed_mm_s: float | None = None, force_n: float | None = None
    ) -> MoveResult:
        """Drive the fingers to ``width_mm`` opening and wait until the move ends.

        Default speed and force are the model's maximum. Returns reached / object detected
        while closing or opening / stopped (by :meth:`stop`). Raises the typed fault if the
        gripper faults, GripperMoveTimeout after move_timeout_s.
        """
        spec = self.model
        position = self.stroke.to_count(width_mm)
        speed = speed_byte(spec, spec.speed_range_mm_s[1] if speed_mm_s is None else speed_mm_s)
        force = force_byte(spec, spec.force_range_n[1] if force_n is None else force_n)
        command = encode_command(act=True, gto=True, position=position, speed=speed, force=force)
        status = self.last_status or await self.read_status()
        if status.gACT == 0:
            # Writing rACT = 1 here would start an activation run (fingers close and open
            # fully), which nobody asked for: refuse instead.
            raise GripperActivationRequired(detail="call activate() before move()")
        self._stop_requested.clear()
        if self._last_command is not None and self._last_command[1] == command[1]:
            # The same rPR again changes nothing after a contact (spec §2.5): drop rGTO first.
            await self.write_command(encode_command(act=True, position=position))
        await self.write_command(command)
        return await self._await_move_end(position)

    async def aim(
        self, width_mm: float, speed_mm_s: float | None = None, force_n: float | None = None
    ) -> MoveResult:
        """Set a new target and read the status, in one FC23 exchange, without waiting for the
        move: the fingers head for the newest target whenever it changes (a streamed regrasp,
        one exchange every ~10 ms). The outcome is the status's: ``moving`` until the fingers
        stop at the target or on an object. A faulted status raises its typed fault."""
        spec = self.model
        position = self.stroke.to_count(width_mm)
        speed = speed_byte(spec, spec.speed_range_mm_s[1] if speed_mm_s is None else speed_mm_s)
        force = force_byte(spec, spec.force_range_n[1] if force_n is None else force_n)
        command = encode_command(act=True, gto=True, position=position, speed=speed, force=force)
        self._stop_requested.clear()
        status = await self.write_and_read(command)
        self._raise_fault(status)
        if status.gACT == 0:
            raise GripperActivationRequired(detail="call activate() before aim()")
        outcome = "moving" if status.gOBJ == ObjectStatus.MOVING else _OUTCOMES[status.gOBJ]
        return self._result(outcome, status)

    async def _await_move_end(self, position: int) -> MoveResult:
        timeout = self.config.move_timeout_s
        t0 = time.monotonic()
        # Echo first (gPR == rPR): only then is gOBJ about this move (spec §2.7).

        def stopped(s: GripperStatus) -> bool:
            # gGTO = 0 while an action waits for activation (fault 0x05) is not a stop.
            held = s.gGTO == 0 and s.gFLT != 0x05 and s.gSTA == Activation.COMPLETE
            return held or self._stop_requested.is_set()

        echo_timeout = ECHO_TIMEOUT_S + (self.config.activation_timeout_s if self._waiting() else 0)
        status = await self._poll(
            lambda s: (s.gPR == position and s.gGTO == 1) or stopped(s), min(echo_timeout, timeout)
        )
        if status is None:
            raise GripperMoveTimeout(f"gripper did not echo position {position} in time")
        status = await self._poll(
            lambda s: stopped(s) or s.gOBJ != 0, timeout - (time.monotonic() - t0)
        )
        if status is None:
            raise GripperMoveTimeout(f"move to count {position} not finished after {timeout} s")
        if stopped(status):
            return self._result("stopped", status)
        return self._result(_OUTCOMES[status.gOBJ], status)

    def _waiting(self) -> bool:
        """The last status showed activation still running (the move will wait for it)."""
        s = self.last_status
        return s is not None and s.gSTA == Activation.IN_PROGRESS

    def _result(self, outcome: Outcome, status: GripperStatus) -> MoveResult:
        return MoveResult(
            outcome=outcome,
            position_count=status.gPO,
            width_mm=self.stroke.to_mm(status.gPO),
            current_ma=status.current_ma,
            status=status,
        )

    async def stop(self) -> GripperStatus:
        """rGTO = 0: the fingers freeze where they are (FC23, so the status is fresh)."""
        self._stop_requested.set()
        last = self._last_command or encode_command(act=True)
        command = [last[0] & ~(1 << 11), last[1], last[2]]
        return await self.write_and_read(command)

    async def auto_release(self, *, opening: bool = True, timeout_s: float = 10.0) -> GripperStatus:
        """Emergency automatic release (rATR): the fingers go slowly to the open (or closed)
        end. Meant for after an e-stop; it ends in fault 0x0F, which :meth:`clear_fault`
        clears. Returns the final status (gFLT = 0x0F)."""
        await self.write_command(encode_command(act=True, atr=True, ard=opening))
        status = await self._poll(lambda s: s.gFLT == 0x0F, timeout_s, faults=False)
        if status is None:
            raise GripperMoveTimeout(f"automatic release not finished after {timeout_s} s")
        return status

    def _raise_fault(self, status: GripperStatus) -> None:
        if status.gFLT not in TOLERATED_FAULTS:
            raise status.fault()  # type: ignore[misc]
        if status.kFLT:
            raise controller_fault(status.kFLT)

    async def width_mm(self) -> float:
        return self.stroke.to_mm((await self.read_status()).gPO)


_OUTCOMES: dict[ObjectStatus, Outcome] = {
    ObjectStatus.AT_POSITION: "reached",
    ObjectStatus.CONTACT_CLOSING: "object_closing",
    ObjectStatus.CONTACT_OPENING: "object_opening",
}


@contextlib.asynccontextmanager
async def open_gripper(config: GripperLinkConfig) -> AsyncIterator[Gripper]:
    """``async with open_gripper(cfg) as g:`` connect, and close on the way out."""
    gripper = Gripper(config)
    await gripper.connect()
    try:
        yield gripper
    finally:
        await gripper.close()
