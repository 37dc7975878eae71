"""Device health for the whole run, beside the state machine: each device's link and freshness,
and the part's presence from the grasp to the release, watched continuously.

A device that is only looked at when it is next used lets the arm move for seconds with a dead
sensor (issue 16: an FT 300 unplugged after the grasp faulted only at contact G's tare). The
:class:`HealthWatcher` checks every monitor each ``TICK_S`` while a phase runs; the first one
that reports an error faults the run in whatever state it is in, through the executive's
usual fault path (the arm stopped, the gripper holding, the record closed readable).

Monitors (``DeviceMonitor``, one per device, built from the drivers by :func:`driver_monitors`):

- FT 300: its port gone, the stream stopped, or no frame for ``ft_silent_s``
  → ``FTStreamLost`` "FT 300 stream lost: no frame for 104 ms".
- UR RTDE: no state for ``rtde_silent_s`` (by default 50 ms at the e-Series' 500 Hz, 100 ms at
  a CB3's 125 Hz: the rate the controller granted) → ``LinkLost`` "RTDE stream lost: ...".
- 2F: no status reply for ``gripper_silent_s`` → ``RobotiqNoResponse`` "2F not answering: ...";
  where no move polls it, the monitor reads the status every ``gripper_poll_s`` (50 Hz: half
  the 100 Hz a move polls at, and never beside a move's own polling).
- camera, while it streams (a look): no frame for ``camera_stalled_s`` → ``CameraStalled``.
- the part, while held: fingers closed through the part's thickness, or — while they hold
  still as the grasp left them — the 2F's object status no longer "object detected"
  → ``PartLost`` "part lost: ...".
- the run record (``RecordMonitor``, added by ``sdi_hw.executive.session`` for every recorded
  run): its writer failed (a full disk) → ``RecordWriteFailed`` "the run record ... cannot be
  written: ...": a run goes on only while it is recorded.

A violation is confirmed once after ``CONFIRM_S``, in which the event loop reads whatever has
arrived meanwhile: a stall of this process (every stream looks old at once) is not a device's.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable, Coroutine, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from sdi_hw.drivers.camera.errors import CameraStalled
from sdi_hw.drivers.robotiq.errors import FTStreamLost, RobotiqNoResponse
from sdi_hw.drivers.ur.errors import LinkLost
from sdi_hw.executive.errors import PartLost
from sdi_hw.executive.ports import DeviceMonitor, PlanLike, RunView

if TYPE_CHECKING:
    from sdi_hw.drivers.camera.camera import Camera
    from sdi_hw.drivers.robotiq.ft300 import FT300
    from sdi_hw.drivers.robotiq.gripper import Gripper
    from sdi_hw.drivers.ur.arm import Arm
    from sdi_hw.record import RunRecorder

#: How often the watcher looks at every monitor (s).
TICK_S = 0.01
#: Before a violation faults the run: one more look this much later (s), the loop having read
#: what arrived meanwhile.
CONFIRM_S = 0.005
#: How long a gap in the RTDE stream that has already ended stays reported (s): past a tick
#: and the confirmation, not into a retry.
GAP_KEPT_S = 0.1
#: The 2F's object status (gOBJ) values that mean "holding an object" (spec §2.4).
OBJECT_HELD = (1, 2)
_GOBJ = {
    0: "fingers moving",
    1: "object while opening",
    2: "object while closing",
    3: "at position",
}
#: Fingers reported closer than this fraction of the part's thickness (or of the plan's least
#: opening, if smaller) while they hold it have closed through where the part must be: the part
#: is lost. Half leaves room for pads that give and a stroke map a little off.
PART_WIDTH_FRACTION = 0.5


@dataclass(frozen=True)
class HealthLimits:
    """How long each device may be silent before the run faults (s). ``rtde_silent_s`` None:
    by the controller's output rate (50 ms at 500 Hz, e-Series; 100 ms below, CB3)."""

    ft_silent_s: float = 0.1
    rtde_silent_s: float | None = None
    gripper_silent_s: float = 0.3
    camera_stalled_s: float = 1.0
    gripper_poll_s: float = 0.02


#: The simulated cell's: its fakes share the executive's 2 cores with the MuJoCo world, and in
#: Table I trials its controller's loop stalled up to 0.48 s and the FT 300's thread 0.23 s
#: (``sdi run``'s ``host`` figures) — scheduling, not dead links. The cell file the simulated
#: cell writes says the same of the FT 300's own watchdog (250 ms) and the UR heartbeat (1 s).
#: The 2F's: 0.6 s was one status read's three tries of 0.2 s (``GripperLinkConfig``), and with
#: five simulated cells on this VM's 2 cores (load 14-18) six ``sdi run``s in a row faulted
#: "2F not answering" after 650-2370 ms in their first states, the fake's replies late on a
#: starved process; 1.5 s is two and a half such reads.
SHARED_HOST = HealthLimits(
    ft_silent_s=0.3, rtde_silent_s=0.5, gripper_silent_s=1.5, camera_stalled_s=2.0
)


def _ms(s: float) -> str:
    return f"{s * 1000:.0f} ms"


class FTMonitor:
    """The FT 300's stream: port, streaming, the newest frame's age."""

    device = "FT 300"

    def __init__(self, ft: FT300, silent_s: float) -> None:
        self.ft, self.silent_s = ft, silent_s

    def check(self, now: float, run: RunView) -> Exception | None:
        ft = self.ft
        if not ft.link_up:
            return FTStreamLost(f"FT 300 stream lost: its port {ft.config.port} is gone")
        if not ft.streaming:
            return FTStreamLost("FT 300 stream lost: the sensor is not streaming")
        s = ft.latest
        age = float("inf") if s is None else now - s.t_host
        if age >= self.silent_s:
            return FTStreamLost(
                f"FT 300 stream lost: no frame for {_ms(age)} (bound {_ms(self.silent_s)})"
            )
        return None

    async def keep_alive(self) -> None:
        return None


class RTDEMonitor:
    """The UR's RTDE state stream: the newest state's age, and gaps in the controller's own
    ``timestamp`` between consecutive states — a drop the client reconnected from within a
    tick or two is still a silence on the wire, while states that waited in this host's
    socket buffer (a stall here) leave no gap in the controller's time."""

    device = "UR RTDE"

    def __init__(self, feed: Any, silent_s: float | None = None) -> None:
        #: ``sdi_hw.drivers.ur.rtde.state.StateFeed`` (the arm's ``rtde``).
        self.feed = feed
        self._silent_s = silent_s
        self._last_ts: float | None = None
        self._gap: tuple[float, float] | None = None  # (controller s, local time it ended)
        self._conns: int | None = None
        self._dropped: float | None = None

    @property
    def silent_s(self) -> float:
        if self._silent_s is not None:
            return self._silent_s
        return 0.05 if self.feed.frequency_hz >= 500 else 0.1

    def _lost(self, gap_s: float, what: str) -> LinkLost:
        return LinkLost(
            f"RTDE stream lost: no state for {_ms(gap_s)}{what} (bound {_ms(self.silent_s)} "
            f"at {self.feed.frequency_hz:g} Hz)"
        )

    def check(self, now: float, run: RunView) -> Exception | None:
        latest = self.feed.latest
        age = float("inf") if latest is None else now - latest.received_at
        if age >= self.silent_s:
            return self._lost(age, "")
        gap = self._gap
        if gap is not None and now - gap[1] < GAP_KEPT_S:
            return self._lost(gap[0], " (a gap in the controller's timestamps)")
        if self._dropped is not None and now - self._dropped < GAP_KEPT_S:
            return LinkLost("RTDE stream lost: the connection dropped (the client reconnected)")
        return None

    def _on_state(self, state: Any) -> None:
        conns = self._connections()
        if self._conns is not None and conns > self._conns:
            self._dropped = float(state.received_at)  # the link dropped; the client redialled
        self._conns = conns
        try:
            ts = float(state.timestamp)
        except (KeyError, TypeError, ValueError):
            return
        last, self._last_ts = self._last_ts, ts
        if last is not None and ts - last >= self.silent_s:
            self._gap = (ts - last, float(state.received_at))

    def _connections(self) -> int:
        stats = getattr(self.feed, "stats", None)
        return int(getattr(stats, "connections", 0))

    async def keep_alive(self) -> None:
        """Listen to every state (in the receive path) for gaps, until cancelled."""
        self._last_ts, self._conns = None, self._connections()
        self.feed.listeners.append(self._on_state)
        try:
            await asyncio.Event().wait()
        finally:
            with contextlib.suppress(ValueError):
                self.feed.listeners.remove(self._on_state)


class GripperMonitor:
    """The 2F's status replies: their age; polled here where no move polls it."""

    device = "2F"

    def __init__(self, gripper: Gripper, silent_s: float, poll_s: float) -> None:
        self.gripper, self.silent_s, self.poll_s = gripper, silent_s, poll_s
        #: When the read now in flight (or failed, unanswered) was asked; None when answered.
        self.asked_at: float | None = None
        self.last_error = ""
        self.polls = 0

    def check(self, now: float, run: RunView) -> Exception | None:
        asked = self.asked_at
        if asked is None:
            return None  # nothing asked of it now (a move's own polls have their timeouts)
        at = self.gripper.last_status_at
        age = now - max(at if at is not None else asked, asked)
        if age >= self.silent_s:
            why = f"; {self.last_error}" if self.last_error else ""
            return RobotiqNoResponse(
                f"2F not answering: no status reply for {_ms(age)} "
                f"(bound {_ms(self.silent_s)}){why}"
            )
        return None

    async def keep_alive(self) -> None:
        """Read the status whenever nobody else has for ``poll_s`` (a move polls at 100 Hz);
        the silence counts from a read asked and not answered (a poll this host was too busy
        to send is not the gripper's)."""
        while True:
            await asyncio.sleep(self.poll_s)
            if self.gripper.status_age_s() < self.poll_s:
                continue
            if self.asked_at is None:
                self.asked_at = time.monotonic()
            try:
                await self.gripper.read_status()
                self.polls += 1
                self.last_error = ""
                self.asked_at = None
            except Exception as exc:  # the check names it once the silence is long enough
                self.last_error = f"{type(exc).__name__}: {exc}"
                await asyncio.sleep(self.poll_s)


class CameraMonitor:
    """The camera while it streams (a look): the newest frame's age. Before the first frame of
    a look the camera may take ``open_s`` to open its source."""

    device = "camera"

    def __init__(self, camera: Camera, stalled_s: float, open_s: float) -> None:
        self.camera, self.stalled_s, self.open_s = camera, stalled_s, open_s

    def check(self, now: float, run: RunView) -> Exception | None:
        cam = self.camera
        if not cam.streaming:
            return None
        f = cam.latest()
        if f is None:
            age = now - (cam.started_at or now) - self.open_s
            what = f"no frame {self.open_s + age:.1f} s after it started"
        else:
            age = now - f.stamp
            what = f"no frame for {age:.2f} s"
        if age >= self.stalled_s:
            err = cam.stats.last_error
            return CameraStalled(
                f"camera stalled: {what} (bound {self.stalled_s:.1f} s)"
                + (f"; {err}" if err else "")
            )
        return None

    async def keep_alive(self) -> None:
        return None


class PartMonitor:
    """The part in the fingers, from the 2F's status (polled by :class:`GripperMonitor`)."""

    device = "part"

    def __init__(self, gripper: Gripper) -> None:
        self.gripper = gripper

    def check(self, now: float, run: RunView) -> Exception | None:
        g = self.gripper
        st, at = g.last_status, g.last_status_at
        if not run.holding or st is None or at is None or at < run.held_at:
            return None
        width = g.stroke.to_mm(st.gPO)
        if width < run.part_min_width_mm:
            return PartLost(
                f"part lost: the fingers closed to {width:.1f} mm (holding the part they stay "
                f"at least {run.part_min_width_mm:.1f} mm apart)"
            )
        if run.grip_still and st.gGTO == 1 and int(st.gOBJ) not in OBJECT_HELD:
            return PartLost(
                f"part lost: the 2F reports no object ({_GOBJ.get(int(st.gOBJ), '?')}) "
                f"with the fingers at {width:.1f} mm"
            )
        return None

    async def keep_alive(self) -> None:
        return None


class RecordMonitor:
    """The run record's writer (``sdi_hw.record.RunRecorder``): failed, or writing."""

    device = "record"

    def __init__(self, recorder: RunRecorder) -> None:
        self.recorder = recorder

    def check(self, now: float, run: RunView) -> Exception | None:
        return self.recorder.failure

    async def keep_alive(self) -> None:
        return None


def part_min_width_mm(thickness_mm: float, plan: PlanLike) -> float:
    """The least finger opening (mm) that still holds the part (``PART_WIDTH_FRACTION``)."""
    openings = [float(w.opening_mm) for w in plan.path if w.opening_mm > 0]
    return PART_WIDTH_FRACTION * min([float(thickness_mm), *openings])


def driver_monitors(
    arm: Arm,
    gripper: Gripper,
    ft: FT300,
    camera: Camera | None = None,
    limits: HealthLimits | None = None,
) -> tuple[DeviceMonitor, ...]:
    """The monitors of a cell's connected drivers (the camera's only when given)."""
    lim = limits or HealthLimits()
    out: list[DeviceMonitor] = [
        FTMonitor(ft, lim.ft_silent_s),
        RTDEMonitor(arm.rtde, lim.rtde_silent_s),
        GripperMonitor(gripper, lim.gripper_silent_s, lim.gripper_poll_s),
        PartMonitor(gripper),
    ]
    if camera is not None:
        out.append(CameraMonitor(camera, lim.camera_stalled_s, camera.cfg.open_timeout_s))
    return tuple(out)


@dataclass(frozen=True)
class HealthFault:
    """A violation the watcher acted on: which monitor, the error, when (monotonic)."""

    device: str
    error: Exception
    t_s: float


class HealthWatcher:
    """Every monitor, every ``tick_s``, while ``view()`` says a phase runs (not None); the first
    confirmed violation goes to ``on_fault(device, error)`` (in a task of its own, so that the
    state machine's cancellations never reach the watcher). Once per episode: a device is
    reported again only after its check came back well, or after no phase ran (a retry that
    resumes with the device still dead faults again)."""

    def __init__(
        self,
        monitors: Sequence[DeviceMonitor],
        view: Callable[[], RunView | None],
        on_fault: Callable[[str, Exception], Coroutine[Any, Any, None]],
        tick_s: float = TICK_S,
    ) -> None:
        self.monitors = tuple(monitors)
        self.view, self.on_fault, self.tick_s = view, on_fault, tick_s
        #: Every violation acted on, in order.
        self.faults: list[HealthFault] = []
        self._reported: set[str] = set()

    def violation(self) -> tuple[str, Exception] | None:
        """The first monitor's error now that was not reported yet (None while no phase runs
        or all are well)."""
        run = self.view()
        if run is None:
            self._reported.clear()
            return None
        now = time.monotonic()
        for m in self.monitors:
            err = m.check(now, run)
            if err is None:
                self._reported.discard(m.device)
            elif m.device not in self._reported:
                return m.device, err
        return None

    async def run(self) -> None:
        """Until cancelled (with the monitors' background polls)."""
        alive = [
            asyncio.create_task(m.keep_alive(), name=f"health-{m.device}") for m in self.monitors
        ]
        try:
            while True:
                await asyncio.sleep(self.tick_s)
                if self.violation() is None:
                    continue
                await asyncio.sleep(CONFIRM_S)
                found = self.violation()
                if found is None:
                    continue
                device, err = found
                self._reported.add(device)
                self.faults.append(HealthFault(device, err, time.monotonic()))
                task = asyncio.create_task(self.on_fault(device, err), name="health-fault")
                await asyncio.wait({task})
        finally:
            for t in alive:
                t.cancel()
            await asyncio.gather(*alive, return_exceptions=True)
