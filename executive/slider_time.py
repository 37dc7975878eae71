"""Time budgets counted at full speed: the pendant's speed slider, read again while a budget
runs, stretches what is left of it.

A phase's deadline or a motion's budget is planned at full speed. Fixing its stretch when it
starts (as the executive did) let a slider lowered mid-phase fault the run with the arm only
slowed (issue 16: "motions slow; timeouts scale, nothing faults"). Here every ``TICK_S`` the
time that passed is counted at the slowdown it had, so the budget runs out when the full-speed
time it allows has been spent, whatever the slider did meanwhile (raised again, the rest
shrinks back).
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from typing import Any

from transitions.extensions.asyncio import AsyncTimeout

#: How often the slider is read again while a budget runs (s): a budget ends at most this
#: late after the slider moved (and a deadline stays within it at a steady slider).
TICK_S = 0.05

#: How much longer than planned a motion takes now (≥ 1; ``ports.slowed_by``).
Slowdown = Callable[[], float]


async def full_speed_sleep(slowdown: Slowdown, seconds: float) -> None:
    """Sleep until ``seconds`` of full-speed time have passed: each step of real time counts
    divided by the slowdown read at its start."""
    left = seconds
    while left > 0:
        k = max(slowdown(), 1.0)
        step = min(left * k, TICK_S)
        await asyncio.sleep(step)
        left -= step / k


@asynccontextmanager
async def slider_timeout(slowdown: Slowdown, seconds: float) -> AsyncIterator[asyncio.Timeout]:
    """``asyncio.timeout`` of ``seconds`` at full speed, re-aimed every ``TICK_S`` by the
    slowdown then (``Timeout.expired()`` tells the budget's end from another timeout)."""
    async with asyncio.timeout(seconds * max(slowdown(), 1.0)) as cm:
        follow = asyncio.create_task(_follow(cm, slowdown, seconds), name="slider-timeout")
        try:
            yield cm
        finally:
            follow.cancel()


async def _follow(cm: asyncio.Timeout, slowdown: Slowdown, seconds: float) -> None:
    loop = asyncio.get_running_loop()
    t, k, left = loop.time(), max(slowdown(), 1.0), seconds
    while True:
        await asyncio.sleep(TICK_S)
        now = loop.time()
        left -= (now - t) / k
        t, k = now, max(slowdown(), 1.0)
        if cm.expired():
            return
        cm.reschedule(now + max(left, 0.0) * k)


class SliderTimeout(AsyncTimeout):
    """A ``transitions`` state feature: the state's ``timeout`` counted at full speed, the
    model giving the slowdown (``Executive.slowdown``): a slider lowered mid-phase stretches
    the rest of the phase's deadline."""

    def create_timer(self, event_data: Any) -> asyncio.Task[None]:
        async def _timeout() -> None:
            try:
                await full_speed_sleep(event_data.model.slowdown, self.timeout)
                await asyncio.shield(self._process_timeout(event_data))
            except asyncio.CancelledError:
                pass

        return asyncio.create_task(_timeout())
