"""What the fake controller did, stamped with ``time.monotonic()`` — for tests and benchmarks.

A client in the same process measures its own latency against these stamps (e.g. from the
tripping sample it received to the controller's ``decel_start``).
"""

from __future__ import annotations

import asyncio
import itertools
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: Events kept (the oldest are dropped); at 500 Hz with an input package per cycle that is
#: about 10 s of history. Kept small: long-lived Python objects make the garbage collector's
#: full passes slow, and a pause of tens of milliseconds is a missed stream of packages.
MAX_EVENTS = 5_000
#: Kinds that come once per cycle (an RTDE input package each 2 ms while a stream runs): they
#: alone would push every other event out of :data:`MAX_EVENTS` within seconds.
PER_CYCLE_KINDS = frozenset({"rtde_input"})
#: The other events (motion starts and stops, faults, programs, messages: a few a second at
#: most) are also kept apart, this many, so a whole run's motion history survives a stream.
MAX_RARE_EVENTS = 20_000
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


class CycleRing:
    """The last :data:`MAX_CYCLES` cycles in one preallocated numpy array.

    No Python object is kept per cycle (that would feed the garbage collector 30 objects a
    cycle); iterating builds :class:`CycleRecord` values on demand, oldest first.
    """

    WIDTH = 2 + 6 * 4

    def __init__(self, size: int = MAX_CYCLES) -> None:
        self._buf = np.zeros((size, self.WIDTH))
        self._n = 0

    def append(self, t: float, timestamp: float, q: Any, qd: Any, pose: Any, twist: Any) -> None:
        row = self._buf[self._n % len(self._buf)]
        row[0] = t
        row[1] = timestamp
        row[2:8] = q
        row[8:14] = qd
        row[14:20] = pose
        row[20:26] = twist
        self._n += 1

    def __len__(self) -> int:
        return min(self._n, len(self._buf))

    def q_back(self, steps: int) -> list[float]:
        """The joints recorded ``steps`` cycles ago (0: the newest); IndexError past the ring."""
        if not 0 <= steps < len(self):
            raise IndexError(steps)
        return self._buf[(self._n - 1 - steps) % len(self._buf), 2:8].tolist()

    def __iter__(self) -> Iterator[CycleRecord]:
        size = len(self._buf)
        start = max(0, self._n - size)
        rows = [self._buf[i % size].copy() for i in range(start, self._n)]
        for r in rows:
            yield CycleRecord(
                float(r[0]),
                float(r[1]),
                tuple(r[2:8].tolist()),
                tuple(r[8:14].tolist()),
                tuple(r[14:20].tolist()),
                tuple(r[20:26].tolist()),
            )


class EventLog:
    """A bounded event list with an awaitable ``wait_for``."""

    def __init__(self) -> None:
        self.events: deque[ControllerEvent] = deque(maxlen=MAX_EVENTS)
        #: Every event but the per-cycle ones, kept longer (see :data:`MAX_RARE_EVENTS`).
        self.rare: deque[ControllerEvent] = deque(maxlen=MAX_RARE_EVENTS)
        self.cycles = CycleRing()
        self._waiters: list[asyncio.Future[None]] = []
        self._count = 0

    def add(self, kind: str, timestamp: float, /, **detail: Any) -> ControllerEvent:
        ev = ControllerEvent(time.monotonic(), timestamp, kind, detail)
        self.events.append(ev)
        if kind not in PER_CYCLE_KINDS:
            self.rare.append(ev)
        self._count += 1
        waiters, self._waiters = self._waiters, []
        for w in waiters:
            if not w.done():
                w.set_result(None)
        return ev

    def find(self, kind: str, /, since: float = 0.0) -> list[ControllerEvent]:
        return [e for e in self.events if e.kind == kind and e.t >= since]

    async def wait_for(
        self,
        kind: str,
        /,
        since: float = 0.0,
        timeout: float = 5.0,  # noqa: ASYNC109 - a bounded wait is what this helper is for
        **match: Any,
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
