"""Recovery from a protective stop through the dashboard server.

Wait out the controller's unlock delay after the stop, close the safety popup, unlock
(retried while the controller says "… until 5s after occurrence"), wait for the safety system
to allow motion, stop whatever program the controller thinks it runs, and upload ours again.
E-stops are not recovered here: a person must release the button and re-power.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Awaitable, Callable

from sdi_hw.drivers.ur.dashboard import DashboardClient
from sdi_hw.drivers.ur.errors import (
    CommandTimeout,
    ControllerRefused,
    EmergencyStop,
    URError,
)
from sdi_hw.drivers.ur.modes import EMERGENCY_STOPS, MAY_MOVE
from sdi_hw.drivers.ur.rtde.client import RTDEClient

#: The longest wait for the whole recovery (the unlock delay included).
RECOVERY_TIMEOUT_S = 15.0
#: Pause between unlock attempts the controller refused as too early.
UNLOCK_RETRY_S = 0.2


async def recover_protective_stop(
    rtde: RTDEClient,
    dashboard: DashboardClient,
    *,
    last_stop_at: float | None,
    unlock_delay_s: float,
    upload: Callable[[], Awaitable[None]],
    timeout_s: float = RECOVERY_TIMEOUT_S,
) -> None:
    """Unlock a protective stop and re-upload the program (``upload``); ``CommandTimeout``
    when not done within ``timeout_s``, ``EmergencyStop`` for an e-stop."""
    s = rtde.latest
    if s is not None and s.integer("safety_mode") in EMERGENCY_STOPS:
        raise EmergencyStop("an e-stop needs a person: release it, then power on")
    if not dashboard.connected:
        await dashboard.connect()
    try:
        async with asyncio.timeout(timeout_s):
            if last_stop_at is not None:
                wait = last_stop_at + unlock_delay_s - time.monotonic()
                if wait > 0:
                    await asyncio.sleep(wait)
            with contextlib.suppress(ControllerRefused):
                await dashboard.close_safety_popup()
            await _unlock(dashboard)
            await rtde.wait_for(lambda st: st.integer("safety_mode") in MAY_MOVE, timeout_s)
            with contextlib.suppress(ControllerRefused):
                await dashboard.stop()
            await upload()
    except TimeoutError as exc:
        if isinstance(exc, URError):
            raise
        raise CommandTimeout(
            f"protective-stop recovery not done within {timeout_s:g} s "
            f"(safety mode {rtde.latest and rtde.latest['safety_mode']})"
        ) from None


async def _unlock(dashboard: DashboardClient) -> None:
    """``unlock protective stop``, again while the controller says it is too early."""
    while True:
        try:
            await dashboard.unlock_protective_stop()
            return
        except ControllerRefused as exc:
            if "5s" not in str(exc) and "5 s" not in str(exc):
                raise
            await asyncio.sleep(UNLOCK_RETRY_S)
