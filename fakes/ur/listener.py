"""The TCP side shared by the fake controller's line and byte servers: accept, track, drop."""

from __future__ import annotations

import asyncio
from abc import ABC, abstractmethod


class TcpListener(ABC):
    """A listening socket with its clients, and the fault state every port of the fake has.

    Subclasses implement ``_client(reader, writer)``; they add their writer to ``writers``
    and their task to ``tasks`` so that ``drop`` and ``stop`` reach them.
    """

    def __init__(self) -> None:
        self.server: asyncio.Server | None = None
        self.writers: set[asyncio.StreamWriter] = set()
        self.tasks: set[asyncio.Task[None]] = set()
        self.stalled_until = 0.0
        self.corrupt = False

    @abstractmethod
    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        """Serve one connection in this port's protocol."""

    async def start(self, host: str, port: int) -> int:
        self.server = await asyncio.start_server(self._client, host, port)
        return self.server.sockets[0].getsockname()[1]

    async def stop(self) -> None:
        if self.server is not None:
            self.server.close()
        self.drop()
        for t in list(self.tasks):
            t.cancel()
        await asyncio.gather(*self.tasks, return_exceptions=True)
        if self.server is not None:
            await self.server.wait_closed()

    def drop(self) -> None:
        """Abort every client connection (the "drop" fault, and shutdown)."""
        for w in list(self.writers):
            w.transport.abort()
