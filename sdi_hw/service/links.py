"""The cell's devices as the service holds them: each connected on its own, kept connected,
their link health, and how fast they stream.

``CellLinks.open`` tries every device at once (the executive's steps, ``connect_arm`` …
``start_camera``); one that fails is down — it shows as down in ``status`` with the reason —
and is tried again every ``RETRY_S`` from then on, while the others serve. Once up, the drivers'
own policies bring a link back (RTDE reconnects and repeats its handshake, the FT 300 reopens
its port, the gripper reopens its port on the next exchange, the camera's thread reopens its
stream); an arm whose RTDE client gave up (``fatal_error``) is closed and tried anew.

Between runs the cell idles: the arm's state comes at ``IDLE_RTDE_HZ``, the FT 300 does not
stream and the camera is off, so that the service costs next to nothing; the gripper's
status and the FT 300's identity are read every ``PROBE_S`` instead, so a link that went away
shows. ``full_rate`` brings the cell back to its configured rates before anything moves.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections.abc import Awaitable, Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from sdi_hw.config.cell import CellConfig
from sdi_hw.drivers.camera.camera import Camera
from sdi_hw.drivers.robotiq.ft300 import FT300, FTEvent
from sdi_hw.drivers.robotiq.gripper import Gripper
from sdi_hw.drivers.ur.arm import Arm
from sdi_hw.executive.adapters import devices_from_drivers
from sdi_hw.executive.cell import connect_arm, connect_ft, connect_gripper, hand_vision
from sdi_hw.executive.health import HealthLimits
from sdi_hw.executive.ports import Devices
from sdi_hw.logs import event
from sdi_hw.service.status import DeviceHealth

log = logging.getLogger(__name__)

DEVICES = ("arm", "gripper", "ft300", "camera")
#: The arm's state rate between runs (Hz): enough for its link, safety mode and speed.
IDLE_RTDE_HZ = 10.0
#: A device that is down is tried again this often (s).
RETRY_S = 5.0
#: Between runs, the gripper's status and the FT 300's identity are read this often (s).
PROBE_S = 5.0
#: One probe may take this long before the device counts as not answering (s).
PROBE_TIMEOUT_S = 3.0
#: Connecting one device (the arm: three interfaces and the program's start; the gripper:
#: its activation) may take this long (s).
CONNECT_TIMEOUT_S = 30.0
#: How often the keeper looks at the links (s).
KEEP_PERIOD_S = 1.0
#: Tries of each device when the service starts, and the pause between them (s).
OPEN_TRIES = 2
OPEN_RETRY_S = 0.5


@dataclass
class Link:
    """One device: its driver while it is up, what closes it, why it is down."""

    name: str
    driver: Any = None
    stack: contextlib.AsyncExitStack | None = None
    #: Why it is down ("" while up).
    error: str = "not tried yet"
    #: Times the service connected it anew after it had been up (the drivers' own reconnects
    #: are added in ``health``).
    reconnects: int = 0
    #: ``time.monotonic()`` of the last sign of life (a probe, a sample, a status).
    heard_at: float | None = None
    tried_at: float = -math.inf
    task: asyncio.Task[None] | None = None
    ups: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def up(self) -> bool:
        return self.driver is not None and not self.error


class CellLinks:
    """The four devices of ``cfg`` (``views``: the hand camera's view poses)."""

    def __init__(
        self,
        cfg: CellConfig,
        views: Mapping[str, Sequence[float]],
        limits: HealthLimits | None = None,
    ) -> None:
        self.cfg = cfg
        self.views = dict(views)
        #: The runs' health watcher limits (``sdi_hw.executive.health``; None: a real cell's).
        self.limits = limits
        self.links = {name: Link(name) for name in DEVICES}
        #: Set by the runner while a run's attempt goes (no probes then, full rates).
        self.busy = False
        self._full = False
        self._keeper: asyncio.Task[None] | None = None
        self._rate_lock = asyncio.Lock()
        self._closed = False
        self._connectors: dict[str, Callable[[contextlib.AsyncExitStack], Awaitable[Any]]] = {
            "arm": self._arm,
            "gripper": self._gripper,
            "ft300": self._ft,
            "camera": self._camera,
        }

    # --- the drivers ----------------------------------------------------------------------

    @property
    def arm(self) -> Arm | None:
        return self.links["arm"].driver if self.links["arm"].up else None

    @property
    def gripper(self) -> Gripper | None:
        return self.links["gripper"].driver if self.links["gripper"].up else None

    @property
    def ft(self) -> FT300 | None:
        return self.links["ft300"].driver if self.links["ft300"].up else None

    @property
    def camera(self) -> Camera | None:
        return self.links["camera"].driver if self.links["camera"].up else None

    def down(self) -> list[Link]:
        """The devices that are down now."""
        self._refresh()
        return [link for link in self.links.values() if not link.up]

    def run_devices(self, stack: contextlib.AsyncExitStack) -> Devices:
        """The executive's ``Devices`` for one run (``stack`` closes its tag locator); every
        device must be up."""
        arm, gripper, ft, camera = self.arm, self.gripper, self.ft, self.camera
        assert arm is not None and gripper is not None and ft is not None and camera is not None
        _, vision = hand_vision(arm, camera, self.views, stack)
        return devices_from_drivers(arm, gripper, ft, vision, camera=camera, limits=self.limits)

    # --- life -----------------------------------------------------------------------------

    async def open(self) -> None:
        """Try every device, at once (a device that fails gets ``OPEN_TRIES`` at first: one
        glitch of a loaded serial line is no reason to start with it down); then keep them
        (``RETRY_S``, ``PROBE_S``)."""

        async def first(link: Link) -> None:
            for attempt in range(OPEN_TRIES):
                if attempt:
                    await asyncio.sleep(OPEN_RETRY_S)
                await self._connect(link)
                if link.up:
                    return

        await asyncio.gather(*(first(link) for link in self.links.values()))
        self._keeper = asyncio.create_task(self._keep(), name="service-links")

    async def close(self) -> None:
        """Stop keeping them and close every driver (reverse order: camera first)."""
        self._closed = True
        tasks = [t for t in (self._keeper, *(lk.task for lk in self.links.values())) if t]
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        for link in reversed(self.links.values()):
            await self._drop(link, "closed")

    async def _drop(self, link: Link, why: str) -> None:
        stack, link.stack, link.driver = link.stack, None, None
        link.error = why
        if stack is not None:
            try:
                await stack.aclose()
            except Exception as exc:  # closing a broken link: say so, go on
                event(log, "close failed", level=logging.WARNING, device=link.name, why=exc)

    # --- connecting -----------------------------------------------------------------------

    async def _connect(self, link: Link) -> None:
        link.tried_at = time.monotonic()
        stack = contextlib.AsyncExitStack()
        try:
            async with asyncio.timeout(CONNECT_TIMEOUT_S):
                driver = await self._connectors[link.name](stack)
        except Exception as exc:
            await stack.aclose()
            why = str(exc) if isinstance(exc, TimeoutError) and str(exc) else _why(exc)
            if link.error != why:
                event(log, "connect failed", level=logging.WARNING, device=link.name, why=why)
            link.error = why
            return
        link.driver, link.stack, link.error = driver, stack, ""
        link.heard_at = time.monotonic()
        link.reconnects += link.ups > 0
        link.ups += 1

    async def _arm(self, stack: contextlib.AsyncExitStack) -> Arm:
        arm = await connect_arm(self.cfg.ur, stack)
        if not self.busy:
            await arm.rtde.set_frequency(IDLE_RTDE_HZ)
        return arm

    async def _gripper(self, stack: contextlib.AsyncExitStack) -> Gripper:
        return await connect_gripper(self.cfg.gripper, stack)

    async def _ft(self, stack: contextlib.AsyncExitStack) -> FT300:
        ft = await connect_ft(self.cfg.ft300, stack, auto_reconnect=True)
        link = self.links["ft300"]
        link.extra["reconnected"] = 0

        def on_event(ev: FTEvent) -> None:
            if ev.kind == "reconnected":
                link.extra["reconnected"] += 1

        ft.add_listener(on_event)
        if not self.busy:
            await ft.stop_stream()
        return ft

    async def _camera(self, stack: contextlib.AsyncExitStack) -> Camera:
        """Streams only during a run's looks: here one frame proves it, then it stops."""
        camera = Camera(self.cfg.camera)
        stack.push_async_callback(camera.stop)
        await camera.start()
        try:
            await camera.next_frame(timeout_s=self.cfg.camera.open_timeout_s + 1.0)
        finally:
            if not self.busy:
                await camera.stop()
        return camera

    # --- keeping --------------------------------------------------------------------------

    async def _keep(self) -> None:
        probed = time.monotonic()
        while True:
            await asyncio.sleep(KEEP_PERIOD_S)
            now = time.monotonic()
            arm = self.links["arm"]
            if arm.up and arm.driver.rtde.fatal_error is not None:
                await self._drop(arm, f"RTDE gave up: {arm.driver.rtde.fatal_error}")
            for link in self.links.values():
                idle = link.task is None or link.task.done()
                if not link.up and idle and now - link.tried_at >= RETRY_S:
                    name = f"connect {link.name}"
                    link.task = asyncio.create_task(self._connect(link), name=name)
            if not self.busy and now - probed >= PROBE_S:
                probed = now
                await self._probe()

    async def _probe(self) -> None:
        """Between runs: the gripper's status and (not streaming) the FT 300's identity."""
        for name, ask in (("gripper", _read_gripper), ("ft300", _read_ft)):
            link = self.links[name]
            if not link.up or self.busy:
                continue
            try:
                async with asyncio.timeout(PROBE_TIMEOUT_S):
                    await ask(link.driver)
            except Exception as exc:
                why = f"no answer: {_why(exc)}"
                if link.extra.get("probe") != why:
                    event(log, "probe failed", level=logging.WARNING, device=name, why=why)
                link.extra["probe"] = why
            else:
                link.extra.pop("probe", None)
                link.heard_at = time.monotonic()

    # --- rates ----------------------------------------------------------------------------

    async def full_rate(self) -> None:
        """The configured rates: the arm's state at ``ur.frequency_hz``, the FT 300 streaming."""
        async with self._rate_lock:
            self.busy = True
            arm, ft = self.arm, self.ft
            if arm is not None:
                await arm.rtde.set_frequency(self.cfg.ur.frequency_hz)
            if ft is not None:
                await ft.start_stream()

    async def idle_rate(self) -> None:
        """Between runs: the arm's state at ``IDLE_RTDE_HZ``, the FT 300 quiet (best effort:
        a device that fails here is found by the next probe)."""
        async with self._rate_lock:
            self.busy = False
            arm, ft = self.arm, self.ft
            with contextlib.suppress(Exception):
                if arm is not None:
                    await arm.rtde.set_frequency(IDLE_RTDE_HZ)
            with contextlib.suppress(Exception):
                if ft is not None:
                    await ft.stop_stream()

    # --- health ---------------------------------------------------------------------------

    def _refresh(self) -> None:
        """Notice what the drivers say: a link gone, a fresh status or sample."""
        now = time.monotonic()
        g = self.links["gripper"]
        if g.driver is not None:
            status = g.driver.last_status
            if status is not None and status is not g.extra.get("status"):
                g.extra["status"], g.heard_at = status, now
        ft = self.links["ft300"]
        if ft.driver is not None and ft.driver.latest is not None:
            t = ft.driver.latest.t_host
            ft.heard_at = max(ft.heard_at or t, t)
        cam = self.links["camera"]
        if cam.driver is not None:
            frame = cam.driver.latest()
            if frame is not None:
                cam.heard_at = max(cam.heard_at or 0.0, frame.stamp)

    def health(self) -> list[DeviceHealth]:
        """Each device's link: up or down, the age of its newest sign of life, reconnects."""
        self._refresh()
        now = time.monotonic()
        return [self._health(link, now) for link in self.links.values()]

    def _health(self, link: Link, now: float) -> DeviceHealth:
        d = link.driver
        age = None if link.heard_at is None else round(now - link.heard_at, 3)
        reconnects = link.reconnects
        connected, detail = link.up, link.error
        if link.up and link.name == "arm":
            age = None if d.rtde.latest is None else round(d.rtde.age_s(), 3)
            reconnects += max(0, d.rtde.stats.connections - 1)
            connected = d.rtde.is_streaming
            detail = arm_detail(d) if connected else "RTDE reconnecting"
        elif link.up and link.name == "gripper":
            reconnects += d.reconnects
            connected = d.connected and "probe" not in link.extra
            detail = link.extra.get("probe", "")
        elif link.up and link.name == "ft300":
            reconnects += link.extra.get("reconnected", 0)
            connected = d.link_up and not (d.streaming and d.stale) and "probe" not in link.extra
            detail = link.extra.get("probe") or _ft_detail(d)
        elif link.up and link.name == "camera":
            detail = "" if d.streaming else "off between looks"
        return DeviceHealth(
            name=link.name, connected=connected, sample_age_s=age, reconnects=reconnects,
            detail=detail,
        )  # fmt: skip


def arm_detail(arm: Arm) -> str:
    """What stops the arm, if anything: a safety stop, or its control program not running."""
    if arm.emergency_stopped.is_set():
        return "emergency stop"
    if arm.protective_stopped.is_set():
        why = arm.safety.stop_reason
        return f"protective stop ({why})" if why else "protective stop"
    s = arm.rtde.latest
    fault = None if s is None else arm.safety.fault(s, arm.session)
    return "" if fault is None else str(fault)


def _ft_detail(ft: FT300) -> str:
    if not ft.link_up:
        return "port lost (reopening)"
    if ft.streaming and ft.stale:
        return "stream stale"
    return "" if ft.streaming else "not streaming between runs"


async def _read_gripper(gripper: Gripper) -> None:
    await gripper.read_status()


async def _read_ft(ft: FT300) -> None:
    if not ft.streaming:
        await ft.identify()


def _why(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    return text if type(exc).__name__ in text else f"{type(exc).__name__}: {text}"
