"""Shared runner of the ``sdi fake gripper`` / ``sdi fake ft300`` commands: start, print the
port as one JSON line, serve until SIGINT or SIGTERM, stop cleanly."""

from __future__ import annotations

import asyncio
import signal
from typing import Any, Protocol

from sdi_hw.output import emit_json, progress


class _Fake(Protocol):
    async def start(self) -> str: ...
    async def stop(self) -> None: ...


async def serve(fake: _Fake, name: str, as_json: bool, extra: dict[str, Any]) -> int:
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    port = await fake.start()
    try:
        if as_json:
            emit_json({"port": port, **extra})
        else:
            print(port, flush=True)
        progress(f"fake {name} on {port}; Ctrl-C to stop")
        await stop.wait()
    finally:
        await fake.stop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
    progress(f"fake {name} stopped")
    return 0
