"""The run's state changes relayed to the simulated cell's control channel (``sim_control`` in
the cell file, ``sdi_hw.fakes.cell_control``), so that faults keyed to a state fire on its
entry. A real cell has no such endpoint: without the key nothing is opened and nothing sent.

``StateRelay`` is a record sink: of every message it keeps only ``/executive/state`` and sends
``{"state": <to>}`` as one JSON line, at once and without waiting (the transport buffers). The
cell's replies are read and dropped; a relay whose cell went away stops sending.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from typing import Any

from sdi_hw.errors import ConfigError

#: Connecting to the simulated cell's control channel (loopback) takes no longer than this.
CONNECT_TIMEOUT_S = 5.0
TOPIC = "/executive/state"
log = logging.getLogger(__name__)


class StateRelay:
    """Sends each state the executive enters to the simulated cell (a ``RecordSink``)."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self._writer = writer
        self._drain = asyncio.create_task(self._read_replies(reader), name="state-relay")
        #: The states sent so far.
        self.sent: list[str] = []

    def write(self, topic: str, payload: dict[str, Any], log_time_ns: int | None = None) -> None:
        if topic != TOPIC or self._writer.is_closing():
            return
        state = str(payload.get("to"))
        self._writer.write(json.dumps({"state": state}).encode() + b"\n")
        self.sent.append(state)

    async def _read_replies(self, reader: asyncio.StreamReader) -> None:
        with contextlib.suppress(ConnectionError, asyncio.IncompleteReadError, ValueError):
            while line := await reader.readline():
                reply = json.loads(line)
                if isinstance(reply, dict) and not reply.get("ok", False):
                    log.warning("simulated cell's control channel: %s", reply.get("error"))
        self._writer.close()

    async def close(self) -> None:
        self._drain.cancel()
        await asyncio.gather(self._drain, return_exceptions=True)
        self._writer.close()
        with contextlib.suppress(ConnectionError):
            await self._writer.wait_closed()


async def open_state_relay(address: str | None) -> StateRelay | None:
    """The relay to ``address`` (``"HOST:PORT"``), or None without one; a ``ConfigError``
    when nothing answers there."""
    if address is None:
        return None
    host, _, port = address.rpartition(":")
    try:
        async with asyncio.timeout(CONNECT_TIMEOUT_S):
            reader, writer = await asyncio.open_connection(host, int(port))
    except (OSError, TimeoutError, ValueError) as exc:
        raise ConfigError(
            f"key 'sim_control' = {address!r}: no simulated cell's control channel there ({exc})"
        ) from None
    return StateRelay(reader, writer)
