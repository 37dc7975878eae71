"""Real-time stepping of a world: a daemon thread calls ``step()`` on absolute deadlines (one
step per ``dt``) until stopped, and the steps are counted for the bench and the run report.

The thread shares the world's lock through the condition it is given: ``counted`` and
``stats`` are called with it held, ``wait_steps`` takes it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from sdi_hw.fakes.world.errors import WorldError

#: If the stepping thread falls this far behind its deadlines (a busy machine), it stops trying
#: to catch up and re-anchors: world time then lags wall time instead of bursting steps.
MAX_LAG_S = 0.05
#: How long :meth:`Stepper.stop` waits for the stepping thread (a step is < 1 ms).
STOP_TIMEOUT_S = 2.0


@dataclass(frozen=True)
class StepStats:
    """Counters of the stepping, for the bench and the run report."""

    steps: int
    overruns: int
    mean_step_s: float
    max_step_s: float
    realtime: bool


class Stepper:
    """The stepping thread of one world, and its step counters."""

    def __init__(self, step: Callable[[], None], dt: float, stepped: threading.Condition) -> None:
        self._step = step
        self._dt = dt
        self._stepped = stepped
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self.steps = 0
        self._overruns = 0
        self._step_time_sum = 0.0
        self._step_time_max = 0.0

    @property
    def running(self) -> bool:
        """Stepping in real time (started, not stopped)."""
        return self._thread is not None

    def start(self) -> None:
        if self._thread is not None:
            raise WorldError("the world is already stepping")
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="mujoco-world", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread (idempotent); re-raise what killed it, if anything."""
        t, self._thread = self._thread, None
        if t is not None:
            self._stop.set()
            t.join(STOP_TIMEOUT_S)
            if t.is_alive():
                raise WorldError(f"stepping thread did not stop within {STOP_TIMEOUT_S} s")
        if self._error is not None:
            err, self._error = self._error, None
            raise err

    def counted(self, elapsed: float) -> None:
        """One step took ``elapsed`` s (the caller holds the condition): count it, wake
        :meth:`wait_steps`."""
        self.steps += 1
        self._step_time_sum += elapsed
        self._step_time_max = max(self._step_time_max, elapsed)
        self._stepped.notify_all()

    def wait_steps(self, n: int, timeout_s: float) -> bool:
        """Block (a thread, not the loop) until ``n`` more steps ran; False on timeout."""
        with self._stepped:
            goal = self.steps + n
            return self._stepped.wait_for(lambda: self.steps >= goal, timeout_s)

    def stats(self) -> StepStats:
        """The counters (the caller holds the condition)."""
        n = max(self.steps, 1)
        return StepStats(
            steps=self.steps,
            overruns=self._overruns,
            mean_step_s=self._step_time_sum / n,
            max_step_s=self._step_time_max,
            realtime=self._thread is not None,
        )

    def _run(self) -> None:
        deadline = time.perf_counter()
        try:
            while not self._stop.is_set():
                self._step()
                deadline += self._dt
                now = time.perf_counter()
                if now < deadline:
                    time.sleep(deadline - now)
                elif now - deadline > MAX_LAG_S:
                    with self._stepped:
                        self._overruns += 1
                    deadline = now
        except BaseException as exc:  # handed to stop(), which the owner calls
            self._error = exc
