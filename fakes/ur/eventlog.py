"""What the fake controller did, stamped with ``time.monotonic()`` — for tests and benchmarks.

A client in the same process measures its own latency against these stamps (e.g. from the
tripping sample it received to the controller's ``decel_start``).
"""

from __future__ import annotations

import asyncio
import itertools
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

#: Events kept (the oldest are dropped); at 500 Hz with an input package per cycle that is
#: about 40 s of history.
MAX_EVENTS = 20_000
#: Cycle records kept: 20 s at 500 Hz.
MAX_CYCLES = 10_000


@dataclass(frozen=True)
class ControllerEvent:
    t: float
    timestamp: float
    kind: str
    detail: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class CycleRecord:
    t: float
    timestamp: float
    q: tuple[float, ...]
    qd: tuple[float, ...]
    tcp_pose: tuple[float, ...]
    tcp_speed: tuple[float, ...]


class EventLog:
    """A bounded event list with an awaitable ``wait_for``."""

    def __init__(self) -> None:
        self.events: deque[ControllerEvent] = deque(maxlen=MAX_EVENTS)
        self.cycles: deque[CycleRecord] = deque(maxlen=MAX_CYCLES)
        self._waiters: list[asyncio.Future[None]] = []
        self._count = 0

    def add(self, kind: str, timestamp: float, **detail: Any) -> ControllerEvent:
        ev = ControllerEvent(time.monotonic(), timestamp, kind, detail)
        self.events.append(ev)
        self._count += 1
        waiters, self._waiters = self._waiters, []
        for w in waiters:
            if not w.done():
                w.set_result(None)
        return ev

    def find(self, kind: str, since: float = 0.0) -> list[ControllerEvent]:
        return [e for e in self.events if e.kind == kind and e.t >= since]

    async def wait_for(
        self, kind: str, since: float = 0.0, timeout: float = 5.0, **match: Any
    ) -> ControllerEvent:
        """The first event of ``kind`` at or after ``since`` whose detail has ``match``."""
        def hit(e: ControllerEvent) -> bool:
            return (
                e.kind == kind
                and e.t >= since
                and all(e.detail.get(k) == v for k, v in match.items())
            )

        async with asyncio.timeout(timeout):
            seen = self._count
            for e in list(self.events):
                if hit(e):
                    return e
            while True:
                new = min(self._count - seen, len(self.events))
                seen = self._count
                for e in reversed(list(itertools.islice(reversed(self.events), new))):
                    if hit(e):
                        return e
                fut: asyncio.Future[None] = asyncio.get_running_loop().create_future()
                self._waiters.append(fut)
                await fut

