"""Decoded RTDE states and their fan-out: the newest state, listeners, subscriptions, waiters.

``StateFeed`` is the reading half of ``RTDEClient``: the session decodes each data package and
publishes it here, in the receive path, so that listeners and ``wait_for`` predicates run as the
state arrives (no task wake-up per state) and lagging subscribers drop their oldest states.
"""

from __future__ import annotations

import asyncio
import collections
import logging
import time
from collections.abc import AsyncIterator, Callable, Mapping
from dataclasses import dataclass, field

from sdi_hw.drivers.ur.errors import LinkLost, URError
from sdi_hw.drivers.ur.rtde.codec import Value

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class RTDEState:
    """One output data package, decoded, with the local monotonic time it arrived."""

    values: Mapping[str, Value]
    received_at: float
    #: Controller cycles skipped just before this package (0 = none), from ``timestamp``.
    missed_cycles: int = 0

    def __getitem__(self, name: str) -> Value:
        return self.values[name]

    @property
    def timestamp(self) -> float:
        return self.number("timestamp")

    def number(self, name: str) -> float:
        """A scalar output (DOUBLE, INT32, UINT32, …) as a float."""
        value = self.values[name]
        if isinstance(value, tuple):
            raise TypeError(f"RTDE output {name} is a vector, not a number")
        return float(value)

    def integer(self, name: str) -> int:
        """An integer output (``robot_mode``, a register, …)."""
        value = self.values[name]
        if isinstance(value, tuple):
            raise TypeError(f"RTDE output {name} is a vector, not an integer")
        return int(value)

    def vector(self, name: str) -> tuple[float, ...]:
        """A vector output (``actual_TCP_pose``, …)."""
        value = self.values[name]
        if not isinstance(value, tuple):
            raise TypeError(f"RTDE output {name} is a scalar, not a vector")
        return value


@dataclass
class StreamStats:
    """Counters since ``connect()`` (across reconnects)."""

    packages: int = 0
    missed_cycles: int = 0
    gaps: int = 0
    connections: int = 0
    errors: list[URError] = field(default_factory=list)


class Subscriber:
    """A bounded queue of states; when the consumer lags, the oldest are dropped."""

    def __init__(self, depth: int) -> None:
        self.items: collections.deque[RTDEState] = collections.deque(maxlen=depth)
        self.event = asyncio.Event()
        self.dropped = 0

    def push(self, state: RTDEState) -> None:
        if len(self.items) == self.items.maxlen:
            self.dropped += 1
        self.items.append(state)
        self.event.set()


class StateFeed:
    """The newest state and everything waiting on the next ones.

    The owner publishes each decoded state (``_publish``) and fails the waiters when its link
    drops (``_fail_waiters``); ``_live`` and ``_down`` say whether states can still come.
    """

    def __init__(self, frequency_hz: float) -> None:
        #: The output rate (Hz) the states arrive at.
        self.frequency_hz = frequency_hz
        self.latest: RTDEState | None = None
        #: Called (synchronously, in the receive path) for every new state.
        self.listeners: list[Callable[[RTDEState], None]] = []
        self._subscribers: set[Subscriber] = set()
        self._waiters: set[asyncio.Future[RTDEState]] = set()

    def _live(self) -> bool:
        """New states can still arrive (the link is up and not closing)."""
        raise NotImplementedError

    def _down(self) -> LinkLost:
        """The error for "no more states on this link"."""
        return LinkLost("RTDE link is down")

    def _publish(self, state: RTDEState) -> None:
        self.latest = state
        for sub in self._subscribers:
            sub.push(state)
        for listener in tuple(self.listeners):
            try:
                listener(state)
            except Exception:  # a listener's bug must not take the link down
                log.exception("RTDE state listener %r failed", listener)

    def _fail_waiters(self, message: str) -> None:
        """The link is gone: every ``wait_for`` fails with ``LinkLost``, every ``states()`` ends."""
        for waiter in self._waiters:
            if not waiter.done():
                waiter.set_exception(LinkLost(message))
        for sub in self._subscribers:
            sub.event.set()

    # --- reading state --------------------------------------------------------------------

    def age_s(self) -> float:
        """Seconds since the newest state arrived (inf when there is none)."""
        if self.latest is None:
            return float("inf")
        return time.monotonic() - self.latest.received_at

    def is_fresh(self, cycles: float = 3.0) -> bool:
        """The newest state is at most ``cycles`` output periods old."""
        return self.age_s() <= cycles / self.frequency_hz

    async def states(self, depth: int = 64) -> AsyncIterator[RTDEState]:
        """Every new state from now on (oldest dropped if the consumer lags ``depth``).

        Ends with ``LinkLost`` when the link drops (iterate again after a reconnect).
        """
        sub = Subscriber(depth)
        self._subscribers.add(sub)
        try:
            while True:
                while sub.items:
                    yield sub.items.popleft()
                if not self._live():
                    raise self._down()
                sub.event.clear()
                await sub.event.wait()
        finally:
            self._subscribers.discard(sub)

    async def wait_for(self, predicate: Callable[[RTDEState], bool], timeout_s: float) -> RTDEState:
        """The first state (the current one included) for which ``predicate`` holds.

        The predicate runs in the receive path as each state is decoded (no task wake-up per
        state); an exception it raises is raised here. ``LinkLost`` if the link drops,
        ``TimeoutError`` after ``timeout_s``.
        """
        if self.latest is not None and predicate(self.latest):
            return self.latest
        if not self._live():
            raise self._down()
        fut: asyncio.Future[RTDEState] = asyncio.get_running_loop().create_future()

        def listener(state: RTDEState) -> None:
            if fut.done():
                return
            try:
                if predicate(state):
                    fut.set_result(state)
            except Exception as exc:  # handed to the waiter, never to the receive path
                fut.set_exception(exc)

        self.listeners.append(listener)
        self._waiters.add(fut)
        try:
            async with asyncio.timeout(timeout_s):
                return await fut
        finally:
            self.listeners.remove(listener)
            self._waiters.discard(fut)
