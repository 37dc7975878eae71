"""The FT 300's serial link: one exclusive pyserial-asyncio-fast connection, and the policy for
getting it back after an unplug.

The link knows bytes, not frames: every chunk received goes to ``on_bytes``, and the loss of the
port to ``on_lost`` (with ``deliberate`` telling a close we asked for from an unplug). Getting
the link back is two things: :meth:`FTSerialLink.reopen` tries the same path until a deadline,
and :meth:`FTSerialLink.keep_reconnecting` runs the device's whole restore (reopen, identify,
restart the stream) in a task until it succeeds or the link is closed.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Awaitable, Callable

import serial
import serial_asyncio_fast

from sdi_hw.config.robotiq import FT300Config
from sdi_hw.drivers.robotiq.errors import FTLinkLost, RobotiqError, RobotiqLinkError

log = logging.getLogger(__name__)

#: Time for the transport to report closed after close() (it closes in an executor thread).
CLOSE_TIMEOUT_S = 2.0
#: Pause between reopen attempts after the port went away.
REOPEN_INTERVAL_S = 0.05


class _Protocol(asyncio.Protocol):
    def __init__(self, link: FTSerialLink) -> None:
        self.link = link
        self.closed: asyncio.Future[None] = asyncio.get_running_loop().create_future()

    def data_received(self, data: bytes) -> None:
        self.link.on_bytes(data)

    def connection_lost(self, exc: Exception | None) -> None:
        if not self.closed.done():
            self.closed.set_result(None)
        self.link._connection_lost(self, exc)


class FTSerialLink:
    """The sensor's port (19200 8N1, opened exclusively); :class:`FTLinkLost` on writes while
    it is down."""

    def __init__(
        self,
        config: FT300Config,
        on_bytes: Callable[[bytes], None],
        on_lost: Callable[[Exception | None, bool], None],
    ) -> None:
        self.config = config
        self.on_bytes = on_bytes
        self.on_lost = on_lost
        #: The port is open and has not gone away.
        self.up = False
        #: A close we asked for is under way: the loss that follows is not an unplug.
        self.closing = False
        self._transport: asyncio.Transport | None = None
        self._protocol: _Protocol | None = None
        self._reconnect_task: asyncio.Task[None] | None = None

    @property
    def is_open(self) -> bool:
        """A transport exists (it may be closing)."""
        return self._transport is not None

    async def open(self) -> None:
        """Open the port once; :class:`RobotiqLinkError` if it cannot be."""
        loop = asyncio.get_running_loop()
        c = self.config
        self.closing = False
        try:
            transport, protocol = await serial_asyncio_fast.create_serial_connection(
                loop,
                lambda: _Protocol(self),
                c.port,
                baudrate=c.baudrate,
                bytesize=serial.EIGHTBITS,
                parity=serial.PARITY_NONE,
                stopbits=serial.STOPBITS_ONE,
                exclusive=True,
            )
        except (serial.SerialException, OSError) as exc:
            raise RobotiqLinkError(f"cannot open FT 300 port {c.port}: {exc}") from exc
        self._transport, self._protocol = transport, protocol  # type: ignore[assignment]
        self.up = True

    async def reopen(self, timeout_s: float) -> None:
        """Open the same path, trying again every ``REOPEN_INTERVAL_S`` for ``timeout_s``, then
        :class:`RobotiqLinkError`."""
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                await self.open()
                return
            except RobotiqLinkError:
                if time.monotonic() > deadline:
                    raise
                await asyncio.sleep(REOPEN_INTERVAL_S)

    async def close(self) -> None:
        """Close the port and wait (at most ``CLOSE_TIMEOUT_S``) until it is closed."""
        self.closing = True
        transport, protocol = self._transport, self._protocol
        self._transport = self._protocol = None
        if transport is not None and protocol is not None:
            transport.close()
            async with asyncio.timeout(CLOSE_TIMEOUT_S):
                await protocol.closed
        self.up = False

    def write(self, data: bytes) -> None:
        if self._transport is None or not self.up:
            raise FTLinkLost(f"FT 300 port {self.config.port} is not open")
        self._transport.write(data)

    def _connection_lost(self, protocol: _Protocol, exc: Exception | None) -> None:
        if protocol is not self._protocol:
            return  # an old connection we closed ourselves
        self._transport = self._protocol = None
        self.up = False
        self.on_lost(exc, self.closing)

    # --- the reconnect policy ---------------------------------------------------------------
    def keep_reconnecting(self, restore: Callable[[], Awaitable[object]]) -> None:
        """Run ``restore()`` in a task until it succeeds (unless one runs already); a
        :class:`RobotiqError` means the port is still away or not answering yet."""
        if self._reconnect_task is None:
            self._reconnect_task = asyncio.get_running_loop().create_task(
                self._reconnect_forever(restore), name="ft300-reconnect"
            )

    async def stop_reconnecting(self) -> None:
        """Mark the link as closing and end a reconnect task (unless it is the caller)."""
        self.closing = True
        task, self._reconnect_task = self._reconnect_task, None
        if task is not None and task is not asyncio.current_task():
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)

    async def _reconnect_forever(self, restore: Callable[[], Awaitable[object]]) -> None:
        try:
            while True:
                try:
                    await restore()
                    return
                except RobotiqError as exc:  # port still away, or not answering yet
                    log.warning("FT 300 reconnect failed, trying again: %s", exc)
                    await asyncio.sleep(REOPEN_INTERVAL_S)
        finally:
            if self._reconnect_task is asyncio.current_task():
                self._reconnect_task = None
