"""``sdi sim`` started once for a whole test module or session: ``SimChild`` kept in a thread of
its own with its own event loop, so that sync fixtures of any scope can hold it while each test
runs on its own loop; and a one-shot client of the simulated cell's control channel."""

from __future__ import annotations

import asyncio
import json
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sdi_hw.fakes.cell_process import SimChild

START_TIMEOUT_S = 120.0


@contextmanager
def sim_in_thread(workdir: Path, scenario: str = "card") -> Iterator[SimChild]:
    """A running ``sdi sim`` child (its ``config_path`` and ``endpoints``), stopped on exit."""
    sim = SimChild(scenario, workdir=workdir)
    started = threading.Event()
    failure: list[BaseException] = []
    held: list[tuple[asyncio.AbstractEventLoop, asyncio.Event]] = []

    async def hold() -> None:
        stop = asyncio.Event()
        try:
            await sim.start()
        except BaseException as exc:
            failure.append(exc)
            started.set()
            return
        held.append((asyncio.get_running_loop(), stop))
        started.set()
        try:
            await stop.wait()
        finally:
            await sim.stop()

    thread = threading.Thread(target=asyncio.run, args=(hold(),), name="sim-holder")
    thread.start()
    try:
        if not started.wait(START_TIMEOUT_S):
            raise TimeoutError(f"sdi sim did not start within {START_TIMEOUT_S:.0f} s")
        if failure:
            raise failure[0]
        yield sim
    finally:
        for loop, stop in held:
            loop.call_soon_threadsafe(stop.set)
        thread.join(60.0)


async def fire(endpoints: dict[str, Any], device: str, hook: str, **args: Any) -> dict[str, Any]:
    """Call one fault hook of the simulated cell now, through its control channel."""
    ctl = endpoints["control"]
    reader, writer = await asyncio.open_connection(ctl["host"], ctl["port"])
    try:
        req = {"cmd": "fire", "device": device, "hook": hook, "args": args}
        writer.write(json.dumps(req).encode() + b"\n")
        reply = json.loads(await reader.readline())
    finally:
        writer.close()
        await writer.wait_closed()
    assert reply["ok"], reply
    return dict(reply)
