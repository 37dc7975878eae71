"""In-process test doubles of the executive's ports (their own tests: ``tests/test_doubles.py``).

A ``DoubleCell`` holds one arm, gripper, force sensor and camera. Each double records what it
was asked (``cell.calls``) and can be told to fail (``cell.fail[("arm", "move_l")] = exc``) or
to block from a given state on (``cell.block_from``), so a test knows the executive is inside
that state's work when it aborts. The force sensor makes contact after a scripted travel per
(state, guarded move) and reports the reaction in the sensor frame; the arm integrates
guarded moves ``rate`` times faster than real time so guarded searches take milliseconds.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from sdi_hw.config.task import Scenario
from sdi_hw.errors import GuardNotTripped
from sdi_hw.executive.ports import Devices, GripOutcome, Sighting, WrenchSample
from sdi_hw.executive.trajectory import to_matrix, to_ur
from sdi_hw.geometry import TaskFrame, rot2, se3

# --- plan double (the planner's documented geometry) -------------------------------------------


@dataclass(frozen=True)
class Wp:
    primitive: str
    theta_deg: float
    psi_deg: float
    opening_mm: float
    tcp_xy_mm: tuple[float, float]
    tool_angle_deg: float


def _wp(prim: str, theta: float, psi: float, l: float, t: float, delta: float) -> Wp:
    th, ps = np.radians(theta), np.radians(psi)
    u = np.array([np.cos(th), np.sin(th)])
    n = np.array([-np.sin(th), np.cos(th)])
    a = (l - delta) * u + t * n
    m = -(rot2(ps) @ n)
    d = delta * np.sin(ps) + t * np.cos(ps)
    tcp = a + d / 2 * m
    phi = theta + psi + 180.0
    return Wp(prim, theta, psi, float(d), (float(tcp[0]), float(tcp[1])), phi)


@dataclass
class PlanDouble:
    feasible: bool
    reason: str
    delta0_mm: float
    theta0_deg: float
    eps1_deg: float
    eps2_deg: float
    path: list[Wp]

    def tcp_pose(self, w: Wp, frame: TaskFrame) -> np.ndarray:
        phi = np.radians(w.tool_angle_deg)
        f = np.cos(phi) * frame.floor_dir + np.sin(phi) * frame.wall_dir
        m = -np.sin(phi) * frame.floor_dir + np.cos(phi) * frame.wall_dir
        r = np.column_stack([m, np.cross(f, m), f])
        p = frame.to_base(np.asarray(w.tcp_xy_mm) / 1e3)
        return se3(r, p)


def plan_for(sc: Scenario) -> PlanDouble:
    """A plan with the planner's shape for a scenario's preset (δ0, θ0, ε1, ε2), 1° steps."""
    p = sc.plan
    l, t = sc.part.length_mm, sc.part.thickness_mm
    d0, th0 = float(p.delta0_mm or l / 3), float(p.theta0_deg or 30.0)
    e1, e2 = p.eps1_deg, p.eps2_deg
    psi_end = 90.0 - e1
    path = [_wp("tilt", th, 0.0, l, t, d0) for th in np.arange(90.0, th0 - 0.5, -1.0)]
    path += [_wp("regrasp", th0, ps, l, t, d0) for ps in np.arange(0.0, psi_end + 0.5, 1.0)]
    path += [_wp("tilt2", th, psi_end, l, t, d0) for th in np.arange(th0, e2 - 0.5, -1.0)]
    path += [_wp("tuck", th, psi_end, l, t, d0) for th in np.arange(e2, -0.5, -1.0)]
    return PlanDouble(True, "", d0, th0, e1, e2, path)


# --- devices -------------------------------------------------------------------------------


@dataclass
class DoubleCell:
    """The shared state of the four doubles."""

    contacts_mm: dict[tuple[str, int], float | None] = field(default_factory=dict)
    stiffness_n_mm: float = 1.0
    rate: float = 10.0
    sample_period_s: float = 0.002
    object_width_mm: float | None = 5.0
    static_force_n: tuple[float, float, float] = (0.0, 0.0, 0.0)
    part_pose: np.ndarray | None = None
    hole_pose: np.ndarray | None = None
    #: Where the last look (``locate_placed``) sees the part after the release: in its pocket
    #: (``default_cell``), None: its tag not seen.
    placed_pose: np.ndarray | None = None
    calls: list[tuple[str, str, dict[str, Any]]] = field(default_factory=list)
    call_times: list[tuple[str, str, float]] = field(default_factory=list)
    fail: dict[tuple[str, str], BaseException] = field(default_factory=dict)
    block_from: str | None = None
    blocking: bool = False
    blocked: asyncio.Event = field(default_factory=asyncio.Event)
    state: str = "idle"
    guarded_index: int = 0
    safety: str | None = None
    ft_error: Exception | None = None
    #: The fingers' speed in ``aim`` (mm/s), None: the commanded speed x ``rate``.
    finger_speed_mm_s: float | None = None
    #: (finger width, pose) at each pose ``servo_follow`` sent.
    followed: list[tuple[float, list[float]]] = field(default_factory=list)
    #: In force mode the arm goes at its compliant speed limit along the pushed axis until
    #: this far (mm: where what it pushes holds the asked force), None: never held.
    force_holds_at_mm: float | None = None

    def on_state(self, state: str) -> None:
        self.state = state
        self.guarded_index = 0
        if state == self.block_from:
            self.blocking = True

    async def enter(self, device: str, command: str, gated: bool = True, **args: Any) -> None:
        self.calls.append((device, command, args))
        self.call_times.append((device, command, time.monotonic()))
        exc = self.fail.pop((device, command), None)
        if exc is not None:
            raise exc
        if gated and self.blocking:
            self.blocked.set()
            await asyncio.Event().wait()  # until cancelled
        await asyncio.sleep(0)

    def commands(self, device: str | None = None) -> list[str]:
        return [c for d, c, _ in self.calls if device is None or d == device]


class ArmDouble:
    def __init__(self, cell: DoubleCell, start_pose: Sequence[float]) -> None:
        self.cell = cell
        self._pose = list(map(float, start_pose))
        self._v: np.ndarray | None = None
        self._v_p0 = np.zeros(3)
        self.contact_at: float | None = None
        #: In force mode: where it started, its velocity (m/s, base) and when.
        self._force: tuple[np.ndarray, np.ndarray, float] | None = None

    def tcp_pose(self) -> list[float]:
        if self._force is not None:
            p0, v, t0 = self._force
            gone = v * (time.monotonic() - t0) * self.cell.rate
            cap = self.cell.force_holds_at_mm
            if cap is not None and np.linalg.norm(gone) * 1e3 > cap:
                gone = gone / np.linalg.norm(gone) * cap / 1e3
            self._pose[:3] = [float(a) for a in p0 + gone]
        return list(self._pose)

    async def force_mode(
        self,
        wrench: Sequence[float],
        selection: Sequence[int],
        *,
        time_s: float,
        frame: Sequence[float],
        limits: Sequence[float],
        damping: float,
    ) -> None:
        """Compliant along one selected axis of ``frame``: moves along it at that axis's
        limit, the way its wrench pushes (``cell.force_holds_at_mm``)."""
        await self.cell.enter(
            "arm",
            "force_mode",
            wrench=list(wrench),
            selection=list(selection),
            frame=list(frame),
            limits=list(limits),
            time_s=time_s,
        )
        self._halt()
        axis = int(np.argmax(selection))
        r = Rotation.from_rotvec(np.asarray(frame[3:], float)).as_matrix()
        v = r[:, axis] * limits[axis] * np.sign(wrench[axis])
        self._force = (np.asarray(self._pose[:3], float), v, time.monotonic())

    async def end_force_mode(self) -> None:
        await self.cell.enter("arm", "end_force_mode", gated=False)
        self._halt()

    def travelled_mm(self) -> float:
        return float(np.linalg.norm(np.asarray(self._pose[:3]) - self._v_p0)) * 1e3

    def _advance(self) -> None:
        """One sample period of guarded motion (``rate`` × real speed), independent of how
        late the sample was: the doubles stay deterministic on a busy machine."""
        if self._v is not None:
            step = self._v * self.cell.sample_period_s * self.cell.rate
            self._pose[:3] = [float(a + b) for a, b in zip(self._pose[:3], step, strict=True)]

    def safety_fault(self) -> str | None:
        return self.cell.safety

    async def restart_if_stopped(self) -> bool:
        return False  # the double's "program" never stops

    async def move_l(self, pose: Sequence[float], speed_m_s: float, accel_m_s2: float) -> None:
        await self.cell.enter("arm", "move_l", pose=list(pose), speed_m_s=speed_m_s)
        self._halt()
        await asyncio.sleep(0.001)
        self._pose = list(map(float, pose))

    @property
    def servo_period_s(self) -> float:
        return 0.008

    #: The pendant's speed slider (a test sets it); the double's motions do not slow by it.
    speed_slider = 1.0

    def speed_fraction(self) -> float:
        return self.speed_slider

    async def move_until(
        self, direction, speed_m_s, samples, condition, *, max_distance_m, accel_m_s2
    ) -> SimpleNamespace:
        await self.cell.enter(
            "arm",
            "move_until",
            direction=list(direction),
            speed_m_s=speed_m_s,
            max_distance_m=max_distance_m,
        )
        key = (self.cell.state, self.cell.guarded_index)
        self.cell.guarded_index += 1
        self.contact_at = self.cell.contacts_mm.get(key)
        self.tcp_pose()
        d = np.asarray(direction, float)
        self._v = d / np.linalg.norm(d) * speed_m_s
        self._v_p0 = np.asarray(self._pose[:3], float)
        try:
            async for sample in samples:
                if condition(sample):
                    self._halt()
                    return SimpleNamespace(sample=sample, final_pose=np.array(self._pose))
                if self.travelled_mm() >= max_distance_m * 1e3:
                    break
                self._advance()
        finally:
            self._halt()
        raise GuardNotTripped(f"moved {max_distance_m} m without the condition holding")

    async def servo_path(self, poses: Sequence[Sequence[float]]) -> None:
        await self.cell.enter("arm", "servo_path", n=len(poses), last=list(poses[-1]))
        self._halt()
        # Paced against absolute deadlines, as a controller does (no drift from late wakeups).
        period = self.servo_period_s / self.cell.rate
        t_next = time.monotonic()
        for p in poses:
            self._pose = list(map(float, p))
            t_next += period
            await asyncio.sleep(max(0.0, t_next - time.monotonic()))

    async def servo_follow(self, next_pose, limit_s: float) -> None:
        """As ``servo_path``, the poses asked for one period at a time (``limit_s``: the
        driver's ``CommandTimeout``, as a ``TimeoutError``)."""
        await self.cell.enter("arm", "servo_follow", limit_s=limit_s)
        self._halt()
        period = self.servo_period_s / self.cell.rate
        t_next = time.monotonic()
        async with asyncio.timeout(limit_s):
            while (p := next_pose()) is not None:
                self._pose = list(map(float, p))
                self.cell.followed.append((self.gripper.width_mm, list(self._pose)))
                t_next += period
                await asyncio.sleep(max(0.0, t_next - time.monotonic()))

    async def stop(self, decel_m_s2: float) -> None:
        await self.cell.enter("arm", "stop", gated=False, decel_m_s2=decel_m_s2)
        self.cell.blocking = False
        self._halt()

    def _halt(self) -> None:
        self.tcp_pose()  # a force mode's pose, frozen where it got to
        self._force = None
        self._v = None
        self.contact_at = None

    gripper: GripperDouble

    def moving_direction(self) -> np.ndarray | None:
        if self._v is None or np.linalg.norm(self._v) == 0:
            return None
        return self._v / np.linalg.norm(self._v)


class GripperDouble:
    def __init__(self, cell: DoubleCell) -> None:
        self.cell = cell
        self.width_mm = 85.0

    async def move(self, width_mm: float, speed_mm_s: float, force_n: float) -> GripOutcome:
        await self.cell.enter("gripper", "move", width_mm=width_mm, speed_mm_s=speed_mm_s)
        # As the driver does: values outside the 2F-85's datasheet ranges are refused.
        if not (20.0 <= speed_mm_s <= 150.0 and 20.0 <= force_n <= 235.0 and 0 <= width_mm <= 85):
            raise ValueError(f"gripper move out of range: {width_mm}, {speed_mm_s}, {force_n}")
        obj = self.cell.object_width_mm
        closing = width_mm < self.width_mm
        await asyncio.sleep(0.001)
        if (
            closing
            and obj is not None
            and self.width_mm > obj > width_mm
            and self.cell.state == "grasp"
            and self._at_part()
        ):
            self.width_mm = obj
            return GripOutcome("object_closing", obj)
        self.width_mm = width_mm
        return GripOutcome("reached", width_mm)

    async def aim(self, width_mm: float, speed_mm_s: float, force_n: float) -> GripOutcome:
        """A new target: the fingers go towards it at ``speed_mm_s`` (x ``cell.rate``, or
        ``cell.finger_speed_mm_s`` when set: slow fingers) from where the last aim left them."""
        await self.cell.enter("gripper", "aim", width_mm=width_mm, speed_mm_s=speed_mm_s)
        if not (20.0 <= speed_mm_s <= 150.0 and 20.0 <= force_n <= 235.0 and 0 <= width_mm <= 85):
            raise ValueError(f"gripper aim out of range: {width_mm}, {speed_mm_s}, {force_n}")
        now = time.monotonic()
        if self._aimed_at is not None:
            v = self.cell.finger_speed_mm_s or speed_mm_s * self.cell.rate
            reach = v * (now - self._aimed_at)
            self.width_mm += float(np.clip(self._target - self.width_mm, -reach, reach))
        self._aimed_at, self._target = now, width_mm
        await asyncio.sleep(0.001)
        at = abs(self.width_mm - width_mm) < 1e-9
        return GripOutcome("reached" if at else "moving", self.width_mm)

    _aimed_at: float | None = None
    _target = 0.0

    def _at_part(self) -> bool:
        # The part is between the fingers once the fingertips are below its top edge.
        arm = self.arm
        return self.cell.part_pose is not None and arm.tcp_pose()[2] < self.cell.part_pose[2, 3]

    arm: ArmDouble

    async def stop(self) -> None:
        await self.cell.enter("gripper", "stop", gated=False)


class FTDouble:
    def __init__(self, cell: DoubleCell, arm: ArmDouble) -> None:
        self.cell, self.arm = cell, arm
        self._latest: WrenchSample | None = None
        self.subscriptions = []

    @property
    def latest(self) -> WrenchSample | None:
        return self._latest

    def _force_base(self) -> np.ndarray:
        f = np.asarray(self.cell.static_force_n, float)
        d = self.arm.moving_direction()
        if d is not None and self.arm.contact_at is not None:
            pen = self.arm.travelled_mm() - self.arm.contact_at
            if pen > 0:
                f = f - d * pen * self.cell.stiffness_n_mm
        return f

    def subscribe(self) -> FTSubscriptionDouble:
        sub = FTSubscriptionDouble(self)
        self.subscriptions.append(sub)
        return sub

    subscriptions: list[FTSubscriptionDouble]

    def sample(self) -> WrenchSample:
        r = to_matrix(self.arm.tcp_pose())[:3, :3]
        f = r.T @ self._force_base()
        s = WrenchSample(time.monotonic(), (float(f[0]), float(f[1]), float(f[2])))
        self._latest = s
        return s

    async def tare(self) -> None:
        await self.cell.enter("ft", "tare")


class FTSubscriptionDouble:
    """Samples every ``sample_period_s``; ``cell.ft_error`` raises once, as the driver does."""

    def __init__(self, ft: FTDouble) -> None:
        self.ft = ft
        self.closed = False
        self._first = True

    def __aiter__(self) -> FTSubscriptionDouble:
        return self

    async def __anext__(self) -> WrenchSample:
        if self.closed:
            raise StopAsyncIteration
        if not self._first:
            await asyncio.sleep(self.ft.cell.sample_period_s)
        self._first = False
        err = self.ft.cell.ft_error
        if err is not None:
            self.ft.cell.ft_error = None
            raise err
        return self.ft.sample()

    def close(self) -> None:
        self.closed = True


class VisionDouble:
    def __init__(self, cell: DoubleCell) -> None:
        self.cell = cell

    async def _locate(self, target: str) -> Sighting:
        await self.cell.enter("camera", f"locate_{target}")
        pose = self.cell.part_pose if target == "part" else self.cell.hole_pose
        if pose is None:
            return Sighting(False, None, time.monotonic(), "not seen")
        return Sighting(True, np.array(pose), time.monotonic())

    async def locate_part(self) -> Sighting:
        return await self._locate("part")

    async def locate_hole(self) -> Sighting:
        return await self._locate("hole")

    async def locate_placed(self) -> tuple[Sighting, Sighting]:
        await self.cell.enter("camera", "locate_placed")
        now = time.monotonic()
        part, hole = self.cell.placed_pose, self.cell.hole_pose
        return (
            Sighting(part is not None, None if part is None else np.array(part), now),
            Sighting(hole is not None, None if hole is None else np.array(hole), now),
        )


def default_cell(sc: Scenario) -> DoubleCell:
    """A level hole at (0.6, 0, 0), the part standing at (0.4, 0.2, 0.1)."""
    cell = DoubleCell(object_width_mm=sc.part.thickness_mm)
    part = np.eye(4)
    part[:3, 3] = (0.4, 0.2, 0.1)
    cell.part_pose = part
    frame = TaskFrame.level((0.6, 0.0, 0.0), 0.0)
    if sc.hole.orientation == "vertical":
        frame = TaskFrame.vertical((0.6, 0.0, 0.3), (-1.0, 0.0, 0.0))
    from sdi_hw.geometry import hole_pose_matrix

    cell.hole_pose = hole_pose_matrix(frame)
    from sdi_hw.executive.placed import pocket_pose

    cell.placed_pose = pocket_pose(sc, cell.hole_pose, from_g_mm=0.5)
    from sdi_hw.executive.options import CellOptions

    opt = CellOptions()
    prof = opt.profile(sc)
    clearance, offset = prof.clearance_mm, prof.approach_offset_mm
    cell.contacts_mm = {
        **search_contacts(sc, prof, "grasp", [opt.edge_clearance_mm]),
        **search_contacts(
            sc, prof, "contact_g", [sc.hole.depth_mm + clearance, min(offset, sc.hole.floor_mm / 2)]
        ),
    }
    return cell


def search_contacts(
    sc: Scenario, prof: Any, state: str, expected_mm: Sequence[float]
) -> dict[Any, Any]:
    """The double's contacts for a state's guarded searches, each meeting its contact where
    the executive expects it: a search with a fast free stretch (``prof.search_fast_mm_s``,
    above the scenario's search speed) is two guarded moves for the double, nothing in the
    first, the contact ``search_margin_mm`` into the second (a double's contact is counted
    from its move's start)."""
    fast = prof.search_fast_mm_s > sc.speeds.search_mm_s
    out: dict[tuple[str, int], float | None] = {}
    i = 0
    for e in expected_mm:
        free = max(0.0, e - prof.search_margin_mm) if fast else 0.0
        if free > 0:
            out[(state, i)] = None
            i += 1
        out[(state, i)] = e - free
        i += 1
    return out


def devices_for(cell: DoubleCell) -> Devices:
    arm = ArmDouble(cell, to_ur(se3(np.diag([1.0, -1.0, -1.0]), (0.3, 0.0, 0.4))))
    grip = GripperDouble(cell)
    grip.arm = arm
    arm.gripper = grip
    return Devices(arm=arm, gripper=grip, ft=FTDouble(cell, arm), vision=VisionDouble(cell))


class ListSink:
    """A record sink that keeps every message and tells the cell about state changes."""

    def __init__(self, cell: DoubleCell | None = None) -> None:
        self.cell = cell
        self.messages: list[tuple[str, dict[str, Any]]] = []

    def write(self, topic: str, payload: dict[str, Any], log_time_ns: int | None = None) -> None:
        self.messages.append((topic, payload))
        if topic == "/executive/state" and self.cell is not None:
            self.cell.on_state(payload["to"])

    def topic(self, name: str) -> list[dict[str, Any]]:
        return [p for t, p in self.messages if t == name]


def executive_for(sc: Scenario, **kw: Any) -> tuple[DoubleCell, ListSink, Any]:
    """The default double cell for ``sc``, its sink, and an ``Executive`` on them (``kw``: the
    executive's own keywords: options, deadlines_s, ...)."""
    from sdi_hw.executive.machine import Executive

    cell = default_cell(sc)
    sink = ListSink(cell)
    return cell, sink, Executive(devices_for(cell), sc, plan_for(sc), sink=sink, **kw)


async def run_to_end(ex: Any, timeout_s: float = 20.0) -> Any:
    """``ex.run()`` within ``timeout_s`` (generous: the doubles finish a run in well under a
    second, but the other core may be busy), the executive closed either way."""
    try:
        async with asyncio.timeout(timeout_s):
            return await ex.run()
    finally:
        await ex.close()
