"""The controller clock: absolute deadlines kept by a small thread, work done on the loop.

asyncio timers wake up to a millisecond late (epoll timeouts are whole milliseconds), which is
half a 500 Hz cycle. A thread sleeping to each absolute deadline ``t0 + k·period`` wakes within
tens of microseconds and hands the tick to the event loop with ``call_soon_threadsafe`` (the
loop's self-pipe wakes it at once). All controller state stays on the loop thread; the thread
only keeps time. Ticks the loop has not taken yet are merged: the loop sees the newest cycle
number and can tell how many cycles passed.
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Callable


class CycleClock:
    """Calls ``on_tick(k)`` on ``loop`` for cycle k = 1, 2, … at ``t0 + k·period``."""

    def __init__(self, period_s: float, on_tick: Callable[[int], None], max_lag: int) -> None:
        self.period = period_s
        #: Cycles the thread may fall behind before it jumps to the present (the loop runs
        #: a short backlog cycle by cycle, so no ``timestamp`` is lost to a brief delay).
        self.max_lag = max_lag
        self.on_tick = on_tick
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._latest = 0
        self._pending = False
        self._lock = threading.Lock()
        self._loop: asyncio.AbstractEventLoop | None = None

    def start(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        self._thread = threading.Thread(target=self._run, name="fake-ur-clock", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None

    def _run(self) -> None:
        assert self._loop is not None
        t0 = time.monotonic()
        k = 0
        while not self._stop.is_set():
            k += 1
            delay = t0 + k * self.period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -self.max_lag * self.period:
                k = int((time.monotonic() - t0) / self.period)  # the process was starved
            with self._lock:
                self._latest = k
                if self._pending:
                    continue
                self._pending = True
            try:
                self._loop.call_soon_threadsafe(self._deliver)
            except RuntimeError:  # the loop is closed
                return

    def _deliver(self) -> None:
        with self._lock:
            k = self._latest
            self._pending = False
        if not self._stop.is_set():
            self.on_tick(k)
