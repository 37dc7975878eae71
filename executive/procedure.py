"""The work of each phase of the insertion (Section V-C, steps 1–7, and the paper's variants).

Each public coroutine is one state's work; the state machine (``sdi_hw.executive.machine``) runs it
in the state's ``on_enter`` so an abort or the state's deadline cancels it between awaits. The
procedure keeps what earlier phases learned (the part's top edge, the hole's frame corrected at
contact G) so later phases — and a retry — can use it.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sdi_hw.config.robotiq import GRIPPER_MODELS
from sdi_hw.config.task import Guard, Scenario
from sdi_hw.errors import SdiError
from sdi_hw.executive.errors import (
    ArmSafetyStop,
    ExecutiveError,
    ForceLimitExceeded,
    MotionTimeout,
    NoObjectInGripper,
    NotSeen,
)
from sdi_hw.executive.guarded import GuardTrip, guarded_move, relieve, subscription
from sdi_hw.executive.guards import require_object, require_sighting
from sdi_hw.executive.ports import Devices, PlanLike, WaypointLike, force_norm_n
from sdi_hw.executive.telemetry import NullSink, RecordSink
from sdi_hw.executive.trajectory import (
    path_progress,
    plane_vector,
    resample,
    shift_in_plane,
    to_matrix,
    to_ur,
)
from sdi_hw.geometry import TaskFrame, angle_between_rotations, invert, se3


@dataclass(frozen=True)
class CellOptions:
    """Cell-side distances and limits that are not part of a scenario (mm, s, N)."""

    #: Height of the fingertips above the part's top edge before the edge search.
    edge_clearance_mm: float = 15.0
    #: How far past the expected top edge the search may go before it gives up.
    edge_search_extra_mm: float = 15.0
    #: Lift after the edge search, before opening the gripper around the part.
    edge_retract_mm: float = 5.0
    #: Opening beyond the part's thickness while the fingers go down around it.
    grasp_open_margin_mm: float = 15.0
    grasp_force_n: float = 40.0
    #: Dwell after the fingers report the object, before lifting: the grip force is still
    #: building when the 2F reports contact (on the simulated cell a lift at once let the card
    #: slip 1.5 mm down the pads, which then offsets every pose about G; ``sdi run`` uses
    #: 0.3 s). 0 = none.
    grasp_settle_s: float = 0.0
    grip_speed_mm_s: float = 50.0
    #: Lift out of the holder after grasping.
    lift_mm: float = 60.0
    #: Extra height (base +z) of the transit pose above the approach pose.
    transit_mm: float = 50.0
    #: Height of the part's lower tip above the hole's rim at the approach pose.
    clearance_mm: float = 10.0
    #: Distance of the lower tip from G along the floor at the approach (capped at half the floor).
    approach_offset_mm: float = 10.0
    #: The expedited profile's shorter approach (less search before contact G).
    expedited_clearance_mm: float = 3.0
    expedited_approach_offset_mm: float = 4.0
    #: ... and fewer arm/gripper sync points in its fast regrasp.
    expedited_regrasp_chunk_s: float = 0.5
    #: Its contact searches cross the free stretch (all but the last
    #: ``expedited_search_margin_mm`` before the expected contact) at this speed, guarded as
    #: the rest, which goes at the scenario's ``search_mm_s``: the press left by a trip grows
    #: with the speed at contact (~3.5 N per mm/s on the simulated card), the time of the
    #: free stretch does not need to. 0 = the whole search at ``search_mm_s``.
    expedited_search_fast_mm_s: float = 30.0
    expedited_search_margin_mm: float = 2.0
    #: ... and its release opens the fingers at this speed (the 2F-85's top speed; the cycle
    #: ends when they are open).
    expedited_release_mm_s: float = 150.0
    #: How far past the expected contact a contact search may go.
    contact_extra_mm: float = 10.0
    #: After a contact guard trips, back off at this speed until the reading is down to the
    #: guard's threshold: on a stiff contact the guard's reaction time (a few 100 Hz samples)
    #: leaves a press several times the threshold (19 N for a 4 N guard on the simulated
    #: card), which every later pose computed from the contact would keep.
    relieve_mm_s: float = 1.0
    #: ... for at most this far (a press that does not relieve is a fault); 0 = no back-off
    #: (``sdi run`` uses 2 mm).
    relieve_max_mm: float = 0.0
    #: Gripper force while the fingers slide over the part in regrasp (clamped to the model's
    #: range: 20 N is the 2F-85's least).
    regrasp_force_n: float = 20.0
    #: Opening beyond the last planned opening at release.
    release_margin_mm: float = 10.0
    retreat_mm: float = 40.0
    #: Downward press during the lego push-slide.
    push_press_mm: float = 1.0
    #: A tuck whose planned openings spread wider than this (mm) opens the gripper along the
    #: arm's stream (the fixed-grasp tuck); otherwise the opening stays as the regrasp left it.
    tuck_open_tol_mm: float = 0.5
    #: Compliant tuck (a fixed-opening one, when the scenario sets
    #: ``thresholds.tuck_soft_force_n``): once the wrist force passes that soft limit the
    #: stream stops, the fingers open ``tuck_relief_mm`` more (the part's end B, no longer
    #: squeezed against finger #2, can slide towards its tip) and the tuck goes on from
    #: ``tuck_backoff_deg`` of θ before where it stopped; after ``tuck_relief_max_mm`` in all
    #: only ``max_force_n`` is left. (A B that sticks on finger #2 -- more pad friction than
    #: planned -- turns the tuck into a press of the cell into its receptacle.)
    tuck_relief_mm: float = 1.0
    tuck_relief_max_mm: float = 4.0
    tuck_backoff_deg: float = 2.0
    #: A regrasp chunk lasts at least this long, so the gripper (Modbus, ~10 ms a request)
    #: gets a new opening at a pace it can follow while the arm streams the chunk.
    regrasp_chunk_s: float = 0.25
    #: Deadline for one camera result (the locator averages several frames at ~30 fps).
    vision_timeout_s: float = 5.0
    vision_max_age_s: float = 1.0
    #: Rotation of the sensor frame in the tool frame (rotation vector, rad).
    sensor_in_tool_rotvec: tuple[float, float, float] = (0.0, 0.0, 0.0)


#: Time a motion command may take beyond its planned duration before it counts as stuck:
#: covers the controller's blend and settle at the end of a stream or a linear move.
MOTION_MARGIN_S = 2.0
#: A servo stream may take this much longer than planned before it counts as stuck: the arm
#: sends one pose per RTDE state it receives, so late states (a loaded host) stretch it (a
#: 6 s tilt overran the fixed 2 s margin on the simulated cell with other work running).
#: Measured with two trials' worth of load (2 CPU burners beside one run, load ~3.5 on 2
#: cores): the vertical tilt planned 4.5 s took 7.3 s (x1.63), tilt2 3.3 s took 5.6 s (x1.7);
#: at x1.5 a tilt at the bench's load 5-6 ran out (vertical trial #10, a bare TimeoutError).
#: An arm slower than planned is still on its path (no fault); a stream that stops (no RTDE
#: states) is caught by the link's silence timeout and by the state's deadline.
STREAM_TIME_SLACK = 3.0


#: A stream whose first pose is further than this from the arm (mm) starts with a short
#: linear move to it: 0.2 mm is 0.1 m/s over one 2 ms servo period, well inside the arm's limit.
STREAM_JOIN_MM = 0.2


@dataclass
class Progress:
    """What the live progress line shows; updated by the phases as they go."""

    theta_deg: float = 90.0
    psi_deg: float = 0.0
    # The current streamed segment: start time (monotonic), knot times and angles.
    seg_t0: float = 0.0
    seg_t: Sequence[float] = ()
    seg_theta: Sequence[float] = ()
    seg_psi: Sequence[float] = ()

    def angles(self, now: float) -> tuple[float, float]:
        if len(self.seg_t) >= 2 and now >= self.seg_t0:
            dt = now - self.seg_t0
            return (
                float(np.interp(dt, self.seg_t, self.seg_theta)),
                float(np.interp(dt, self.seg_t, self.seg_psi)),
            )
        return self.theta_deg, self.psi_deg


@dataclass
class Learned:
    """What earlier phases found out, for later phases and retries."""

    part_pose: np.ndarray | None = None
    top_edge_tcp: list[float] | None = None
    grasp_tcp: list[float] | None = None
    holding: bool = False
    frame: TaskFrame | None = None
    contact_frame: TaskFrame | None = None
    trips: dict[str, GuardTrip] = field(default_factory=dict)
    released_at: float | None = None
    #: How far the compliant tuck opened the fingers beyond the plan (mm).
    tuck_relief_mm: float = 0.0


def join_poses(
    here: np.ndarray, there: np.ndarray, step_mm: float, step_deg: float = np.inf
) -> list[list[float]]:
    """UR poses from ``here`` to ``there`` (4×4), at most ``step_mm`` and ``step_deg`` (the
    tool's turn) apart, ``there`` included; none when they are within both already. Position
    linear, rotation slerp."""
    from scipy.spatial.transform import Rotation, Slerp

    gap_mm = float(np.linalg.norm(there[:3, 3] - here[:3, 3])) * 1e3
    gap_deg = float(np.degrees(angle_between_rotations(here[:3, :3], there[:3, :3])))
    if gap_mm <= step_mm and gap_deg <= step_deg:
        return []
    n = max(int(np.ceil(gap_mm / step_mm)), int(np.ceil(gap_deg / step_deg)))
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([here[:3, :3], there[:3, :3]])))
    out = []
    for k in range(1, n + 1):
        f = k / n
        t = np.eye(4)
        t[:3, :3] = slerp([f]).as_matrix()[0]
        t[:3, 3] = here[:3, 3] + f * (there[:3, 3] - here[:3, 3])
        out.append(to_ur(t))
    return out


def _first_exception(eg: BaseExceptionGroup[Any]) -> BaseException:
    exc: BaseException = eg
    while isinstance(exc, BaseExceptionGroup):
        exc = exc.exceptions[0]
    return exc


async def together(*aws: Awaitable[Any]) -> list[Any]:
    """Run awaitables concurrently; on the first failure cancel the rest and raise it."""
    try:
        async with asyncio.TaskGroup() as tg:
            tasks = [tg.create_task(_as_coro(a)) for a in aws]
    except BaseExceptionGroup as eg:
        raise _first_exception(eg) from None
    return [t.result() for t in tasks]


async def _as_coro(a: Awaitable[Any]) -> Any:
    return await a


class SoftForceLimit(Exception):
    """The wrist force passed a phase's soft limit (below ``max_force_n``): the phase eases off."""

    def __init__(self, force_n: float) -> None:
        super().__init__(f"wrist force {force_n:.1f} N over the soft limit")
        self.force_n = force_n


class Procedure:
    """The insertion's phases against the device ports, for one scenario and plan."""

    def __init__(
        self,
        devices: Devices,
        scenario: Scenario,
        plan: PlanLike,
        options: CellOptions | None = None,
        sink: RecordSink | None = None,
    ) -> None:
        self.dev = devices
        self.sc = scenario
        self.plan = plan
        self.opt = options or CellOptions()
        self.sink = sink or NullSink()
        self.learned = Learned()
        self.progress = Progress()
        sp = scenario.speeds
        self.accel_m_s2 = sp.accel_mm_s2 / 1e3 * (2.0 if scenario.variants.expedited else 1.0)
        from scipy.spatial.transform import Rotation

        self.r_tool_sensor = Rotation.from_rotvec(self.opt.sensor_in_tool_rotvec).as_matrix()

    # --- helpers --------------------------------------------------------------------------

    def log(self, message: str, **extra: Any) -> None:
        self.sink.write("/log", {"level": "info", "message": message, **extra})

    def _grip(self, width_mm: float, speed_mm_s: float, force_n: float) -> Awaitable[Any]:
        """A gripper move with speed and force clamped to the model's datasheet range (the
        driver refuses values outside it) and the width to the stroke."""
        spec = GRIPPER_MODELS[self.sc.gripper.model]
        lo_v, hi_v = spec.speed_range_mm_s
        lo_f, hi_f = spec.force_range_n
        width = min(max(width_mm, 0.0), self.sc.gripper.max_opening_mm)
        return self.dev.gripper.move(
            width, min(max(speed_mm_s, lo_v), hi_v), min(max(force_n, lo_f), hi_f)
        )

    def _check_safety(self) -> None:
        fault = self.dev.arm.safety_fault()
        if fault is not None:
            raise ArmSafetyStop(f"arm reports {fault}")

    async def _move_l(self, t: np.ndarray, speed_mm_s: float) -> None:
        self._check_safety()
        here = np.asarray(self.dev.arm.tcp_pose()[:3], float)
        dist_mm = float(np.linalg.norm(t[:3, 3] - here)) * 1e3
        budget = dist_mm / speed_mm_s + 2 * speed_mm_s / 1e3 / self.accel_m_s2 + MOTION_MARGIN_S
        await self._within(
            self.dev.arm.move_l(to_ur(t), speed_mm_s / 1e3, self.accel_m_s2),
            budget,
            f"linear move of {dist_mm:.1f} mm at {speed_mm_s:g} mm/s",
        )

    async def _within(self, motion: Awaitable[Any], budget_s: float, what: str) -> Any:
        """``motion`` within ``budget_s``, else :class:`MotionTimeout` naming it and the arm."""
        t0 = time.monotonic()
        try:
            async with asyncio.timeout(budget_s):
                return await motion
        except TimeoutError as exc:
            if isinstance(exc, SdiError):  # a driver's own, typed timeout says more
                raise
            raise MotionTimeout(
                f"{what} not done after {time.monotonic() - t0:.2f} s (budget {budget_s:.2f} s); "
                f"{self._where()}"
            ) from None

    def _where(self) -> str:
        """Where the arm is, for a timeout's message (the fault adds the last readings)."""
        try:
            tcp = np.asarray(self.dev.arm.tcp_pose()[:3], float) * 1e3
            return "TCP at (" + ", ".join(f"{v:.1f}" for v in tcp) + ") mm"
        except Exception as exc:  # a dead link must not hide the timeout itself
            return f"TCP unknown ({type(exc).__name__})"

    def _shifted_here(self, d_base_mm: Sequence[float]) -> np.ndarray:
        t = to_matrix(self.dev.arm.tcp_pose())
        t[:3, 3] += np.asarray(d_base_mm, float) / 1e3
        return t

    async def _watch_force(self, soft_n: float | None = None) -> None:
        """Raise once the wrist force exceeds the scenario's limit or the arm stops itself
        (``soft_n``: :class:`SoftForceLimit` first, once it exceeds that)."""
        limit = self.sc.thresholds.max_force_n
        with subscription(self.dev.ft) as stream:
            async for s in stream:
                f = force_norm_n(s)
                if soft_n is not None and soft_n < f <= limit:
                    raise SoftForceLimit(f)
                if f > limit:
                    raise ForceLimitExceeded(
                        f"wrist force {f:.1f} N exceeds max_force_n {limit:.1f} N"
                    )
                self._check_safety()
        raise ExecutiveError("the wrench stream ended during a motion")

    async def watched(self, work: Awaitable[Any], soft_n: float | None = None) -> Any:
        """Run ``work`` while watching the force limit and the arm's safety status."""
        watch = asyncio.ensure_future(self._watch_force(soft_n))
        job = asyncio.ensure_future(work)
        try:
            done, _ = await asyncio.wait({watch, job}, return_when=asyncio.FIRST_COMPLETED)
            if job in done:
                return job.result()
            watch.result()
            raise ExecutiveError("force watch ended")
        finally:
            for t in (watch, job):
                t.cancel()
            await asyncio.gather(watch, job, return_exceptions=True)

    async def _guarded(
        self,
        name: str,
        guard: Guard,
        move_plane: Sequence[float],
        travel_mm: float,
        speed_mm_s: float,
        frame: TaskFrame | None,
        tare: bool = True,
        relieve_press: bool = False,
        fast_mm: float = 0.0,
    ) -> GuardTrip:
        """A guarded move along a task-plane direction (or a base one when frame is None);
        ``relieve_press``: then back off until the reading is down to the threshold;
        ``fast_mm``: the first stretch at ``expedited_search_fast_mm_s`` (``guarded_move``)."""
        self._check_safety()
        if frame is not None:
            move = plane_vector(frame, move_plane)
            measure = None if guard.direction is None else plane_vector(frame, guard.direction)
        else:
            move = np.asarray(move_plane, float)
            measure = None if guard.direction is None else np.asarray(guard.direction, float)
        trip = await guarded_move(
            self.dev.arm,
            self.dev.ft,
            name=name,
            guard=guard,
            move_dir_base=move,
            measure_dir_base=measure,
            speed_mm_s=speed_mm_s,
            max_travel_mm=travel_mm,
            accel_m_s2=self.accel_m_s2,
            r_tool_sensor=self.r_tool_sensor,
            tare=tare,
            fast_mm=fast_mm,
            fast_speed_mm_s=self.opt.expedited_search_fast_mm_s,
        )
        if relieve_press and self.opt.relieve_max_mm > 0:
            trip = await relieve(
                self.dev.arm,
                self.dev.ft,
                trip,
                guard=guard,
                move_dir_base=move,
                measure_dir_base=measure,
                release_n=guard.threshold_n,
                speed_mm_s=self.opt.relieve_mm_s,
                max_travel_mm=self.opt.relieve_max_mm,
                accel_m_s2=self.accel_m_s2,
                r_tool_sensor=self.r_tool_sensor,
            )
        self.learned.trips[name] = trip
        self.log(f"guard {name} tripped", value_n=trip.value_n, travelled_mm=trip.travelled_mm)
        return trip

    def _waypoints(self, primitive: str) -> list[WaypointLike]:
        return [w for w in self.plan.path if w.primitive == primitive]

    def _frame(self) -> TaskFrame:
        f = self.learned.contact_frame or self.learned.frame
        if f is None:
            raise ExecutiveError("the hole has not been located")
        return f

    @property
    def contact_theta_deg(self) -> float:
        return 90.0 - self.sc.variants.pre_tilt_deg

    def _nearest(self, primitive: str, theta_deg: float) -> WaypointLike:
        ws = self._waypoints(primitive)
        return min(ws, key=lambda w: abs(w.theta_deg - theta_deg))

    async def _stream(
        self,
        primitive: str,
        ws: Sequence[WaypointLike],
        rate_deg_s: float,
        frame: TaskFrame,
        offset_mm: tuple[float, float] = (0.0, 0.0),
        soft_n: float | None = None,
    ) -> None:
        """Stream the arm along waypoints, neither θ nor ψ faster than ``rate_deg_s``
        (``path_progress``), force-watched (``soft_n``: see :meth:`_watch_force`)."""
        if len(ws) < 2:
            return
        mats = [shift_in_plane(self.plan.tcp_pose(w, frame), frame, *offset_mm) for w in ws]
        prog = path_progress([w.theta_deg for w in ws], [w.psi_deg for w in ws])
        ts, poses = resample(mats, prog, rate_deg_s, self.dev.arm.servo_period_s)
        if not poses:
            return
        knots = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(prog)) / rate_deg_s)])
        thetas = [w.theta_deg for w in ws]
        psis = [w.psi_deg for w in ws]
        self._segment(primitive, knots, thetas, psis)
        self._check_safety()
        # Start where the arm is: a servo stream ends a little short of its last pose (the
        # controller's tracking lag; 1.1 mm after the simulated regrasp), and the arm refuses
        # a first pose that would need more than its top speed in one period.
        # The stream then starts with a few poses from here to its first pose, at most
        # STREAM_JOIN_MM apart and turning the tool no faster than the stream's own rate (a
        # linear move there would cost a command round trip per regrasp chunk). Unbounded in
        # rotation, a first pose 1 deg on from the arm but within 0.2 mm was one servo period
        # away: 500 deg/s into a contact (the dry cell's tuck: 6 -> 89 N in 30 ms).
        period = self.dev.arm.servo_period_s
        join = join_poses(
            to_matrix(self.dev.arm.tcp_pose()), mats[0], STREAM_JOIN_MM, rate_deg_s * period
        )
        poses = join + list(poses)
        planned = float(ts[-1]) + len(join) * period
        await self._within(
            self.watched(self.dev.arm.servo_path(poses), soft_n),
            planned * STREAM_TIME_SLACK + MOTION_MARGIN_S,
            f"{primitive}: servo stream of {len(poses)} poses ({planned:.2f} s planned at "
            f"{rate_deg_s:g} deg/s; budget x{STREAM_TIME_SLACK:g} + {MOTION_MARGIN_S:g} s)",
        )
        self.progress.theta_deg, self.progress.psi_deg = thetas[-1], psis[-1]
        self.progress.seg_t = ()

    def _segment(
        self,
        primitive: str,
        knots: Sequence[float],
        thetas: Sequence[float],
        psis: Sequence[float],
    ) -> None:
        p = self.progress
        p.seg_t0, p.seg_t = time.monotonic(), list(map(float, knots))
        p.seg_theta, p.seg_psi = list(map(float, thetas)), list(map(float, psis))
        self.sink.write(
            "/executive/segment",
            {
                "primitive": primitive,
                "t_s": list(p.seg_t),
                "theta_deg": list(p.seg_theta),
                "psi_deg": list(p.seg_psi),
            },
        )

    # --- phases ---------------------------------------------------------------------------

    async def locate_part(self) -> None:
        """Step 1: the part's pose from the camera (it stands in its holder)."""
        async with asyncio.timeout(self.opt.vision_timeout_s):
            s = await self.dev.vision.locate_part()
        pose = require_sighting(s, "part", time.monotonic(), self.opt.vision_max_age_s)
        if abs(float(pose[2, 2])) < 0.9:
            raise NotSeen("the part does not stand upright in its holder (its z is not vertical)")
        self.learned.part_pose = pose
        self.learned.holding = False

    def grasp_in_part(self) -> np.ndarray:
        """The grasp TCP pose in the part frame, taken from the plan's first waypoint.

        At θ = 90°, ψ = 0 the plan places the tool on the part at δ0 from its top edge; the
        part frame there is z = u (along the part, up), x = n (the upper face's normal),
        origin at the middle of the top edge. Using the plan's own pose keeps the grasp and
        every later planned pose in one tool convention, whatever it is.
        """
        ref = TaskFrame.level((0.0, 0.0, 0.0), 0.0)
        w = self._nearest("tilt", 90.0)
        tool = self.plan.tcp_pose(w, ref)
        u = np.asarray(ref.wall_dir, float)
        n = -np.asarray(ref.floor_dir, float)
        # At ψ = 0 the TCP is mid-thickness (d = t), δ0 below the top edge's middle along u,
        # wherever the plan puts G relative to the corner.
        top = tool[:3, 3] + u * self.plan.delta0_mm / 1e3
        part_ref = se3(np.column_stack([n, np.cross(u, n), u]), top)
        return invert(part_ref) @ tool

    async def grasp(self) -> None:
        """Step 2: find the top edge by a force-guarded descent, then grasp at δ0."""
        opt, sp = self.opt, self.sc.speeds
        part = self.learned.part_pose
        if part is None:
            raise ExecutiveError("grasp before the part was located")
        up = part[:3, 2]
        in_part = self.grasp_in_part()
        # Above the top edge: the grasp pose moved up by δ0 (fingertips at the edge) + clearance.
        lift_to_edge = self.plan.delta0_mm + opt.edge_clearance_mm
        above = part @ in_part
        above[:3, 3] += up * lift_to_edge / 1e3
        await self._move_l(above, sp.travel_mm_s)
        # Closed fingers make a flat pad for the edge search.
        await self._grip(0.0, opt.grip_speed_mm_s, opt.grasp_force_n)
        trip = await self._guarded(
            "edge_search",
            self.sc.thresholds.edge_search,
            -up,
            opt.edge_clearance_mm + opt.edge_search_extra_mm,
            sp.search_mm_s,
            frame=None,
            relieve_press=True,
        )
        # The part's real top edge: where the fingertips stopped, along the part's axis
        # (nominally clearance below the start).
        offset_m = float(
            (np.asarray(trip.tcp_pose[:3], float) - above[:3, 3]) @ up + opt.edge_clearance_mm / 1e3
        )
        measured = part.copy()
        measured[:3, 3] = part[:3, 3] + up * offset_m
        self.learned.top_edge_tcp = trip.tcp_pose
        self.log("top edge", offset_mm=offset_m * 1e3)
        self.learned.part_pose = measured
        grasp_at = measured @ in_part
        retract = grasp_at.copy()
        retract[:3, 3] += up * (self.plan.delta0_mm + opt.edge_retract_mm) / 1e3
        await self._move_l(retract, sp.approach_mm_s)
        width = min(
            self.sc.part.thickness_mm + opt.grasp_open_margin_mm, self.sc.gripper.max_opening_mm
        )
        await self._grip(width, opt.grip_speed_mm_s, opt.grasp_force_n)
        await self._move_l(grasp_at, sp.approach_mm_s)
        out = await self._grip(0.0, opt.grip_speed_mm_s, opt.grasp_force_n)
        require_object(out, "grasp")
        if opt.grasp_settle_s > 0:
            await asyncio.sleep(opt.grasp_settle_s)
        self.learned.holding = True
        self.learned.grasp_tcp = [float(v) for v in self.dev.arm.tcp_pose()]
        await self._move_l(self._shifted_here(up * opt.lift_mm), sp.approach_mm_s)

    async def locate_hole(self) -> None:
        """Step 3: the hole's pose from the camera → the task plane (G at its origin)."""
        async with asyncio.timeout(self.opt.vision_timeout_s):
            s = await self.dev.vision.locate_hole()
        frame = TaskFrame.from_hole_pose(
            require_sighting(s, "hole", time.monotonic(), self.opt.vision_max_age_s)
        )
        up = abs(float(frame.wall_dir[2]))
        want = self.sc.hole.orientation
        if (want == "level" and up < 0.9) or (want == "vertical" and up > 0.3):
            raise NotSeen(
                f"the hole seen is not {want}: its floor normal makes "
                f"{np.degrees(np.arccos(min(1.0, up))):.0f} deg with vertical"
            )
        self.learned.frame = frame
        self.learned.contact_frame = None

    def _approach_offset(self) -> tuple[float, float]:
        h, o = self.sc.hole, self.opt
        fast = self.sc.variants.expedited
        return (
            min(o.expedited_approach_offset_mm if fast else o.approach_offset_mm, h.floor_mm / 2),
            h.depth_mm + (o.expedited_clearance_mm if fast else o.clearance_mm),
        )

    async def approach(self) -> None:
        """Step 4: above the hole, the part perpendicular to it, not touching (pre-tilt: tilted)."""
        if not self.learned.holding:
            raise NoObjectInGripper("approach without the part in the gripper")
        frame = self.learned.frame
        if frame is None:
            raise ExecutiveError("approach before the hole was located")
        sp = self.sc.speeds
        off = self._approach_offset()
        w90 = self._nearest("tilt", 90.0)
        vertical = shift_in_plane(self.plan.tcp_pose(w90, frame), frame, *off)
        # Leave any contact first (a retry may start here): out of the hole along its normal,
        # then up to the transit height, then over the transit pose.
        out_of_hole = np.asarray(frame.wall_dir) * (self.sc.hole.depth_mm + self.opt.clearance_mm)
        await self._move_l(self._shifted_here(out_of_hole), sp.approach_mm_s)
        here = to_matrix(self.dev.arm.tcp_pose())
        lift = max(0.0, (vertical[2, 3] - here[2, 3]) * 1e3) + self.opt.transit_mm
        await self._move_l(self._shifted_here((0.0, 0.0, lift)), sp.travel_mm_s)
        transit = vertical.copy()
        transit[2, 3] += self.opt.transit_mm / 1e3
        await self._move_l(transit, sp.travel_mm_s)
        await self._move_l(vertical, sp.approach_mm_s)
        self.progress.theta_deg, self.progress.psi_deg = 90.0, 0.0
        theta_c = self.contact_theta_deg
        if theta_c < 90.0:
            ws = [w for w in self._waypoints("tilt") if w.theta_deg >= theta_c - 1e-9]
            ws.sort(key=lambda w: -w.theta_deg)
            self.log("pre-tilt before contact", theta_deg=theta_c)
            await self._stream("pre_tilt", ws, sp.tilt_deg_s, frame, off)

    async def contact_g(self) -> None:
        """Step 5: down until the vertical threshold, then along the floor until the side one."""
        frame = self.learned.frame
        if frame is None:
            raise ExecutiveError("contact before the hole was located")
        th, sp, opt = self.sc.thresholds, self.sc.speeds, self.opt
        off_x, off_y = self._approach_offset()

        def free_mm(expected_mm: float) -> float:
            """The stretch of a search crossed fast (expedited only): short of the contact
            expected from the located hole by the margin."""
            if not self.sc.variants.expedited or opt.expedited_search_fast_mm_s <= 0:
                return 0.0
            return max(0.0, expected_mm - opt.expedited_search_margin_mm)

        await self._guarded(
            "contact_down",
            th.contact_down,
            (0.0, -1.0, 0.0),
            off_y + opt.contact_extra_mm,
            sp.search_mm_s,
            frame,
            relieve_press=True,
            fast_mm=free_mm(off_y),
        )
        trip = await self._guarded(
            "contact_side",
            th.contact_side,
            (-1.0, 0.0, 0.0),
            off_x + opt.contact_extra_mm,
            sp.search_mm_s,
            frame,
            # Same orientation as the descent: its zero still holds, and a second tare would
            # zero the floor's reaction away and cost another half second.
            tare=False,
            relieve_press=True,
            fast_mm=free_mm(off_x),
        )
        # Where G really is: the planned contact pose put where the arm now is, in the plane.
        w = self._nearest("tilt", self.contact_theta_deg)
        planned = self.plan.tcp_pose(w, frame)[:3, 3]
        d = np.asarray(trip.tcp_pose[:3], float) - planned
        shift = (d @ frame.floor_dir) * np.asarray(frame.floor_dir) + (
            d @ frame.wall_dir
        ) * np.asarray(frame.wall_dir)
        self.learned.contact_frame = TaskFrame(
            origin=np.asarray(frame.origin) + shift,
            floor_dir=np.asarray(frame.floor_dir),
            wall_dir=np.asarray(frame.wall_dir),
        )
        self.log("contact G", correction_mm=[float(v) * 1e3 for v in shift])
        self.progress.theta_deg, self.progress.psi_deg = self.contact_theta_deg, 0.0

    async def tilt(self) -> None:
        """Step 6: tilt about G, θ → θ0."""
        theta_c = self.contact_theta_deg
        ws = [w for w in self._waypoints("tilt") if w.theta_deg <= theta_c + 1e-9]
        ws.sort(key=lambda w: -w.theta_deg)
        await self._stream("tilt", ws, self.sc.speeds.tilt_deg_s, self._frame())

    async def _coordinated(
        self,
        primitive: str,
        ws: Sequence[WaypointLike],
        rate_deg_s: float,
        chunk_s: float,
    ) -> None:
        """Stream the arm and open the gripper along the planned openings, together.

        The path (in its order) is cut into chunks of at least ``chunk_s`` (timed as
        ``_stream`` times them: ``path_progress``); in each chunk the arm streams its poses
        while the gripper moves to the chunk's last planned opening, and both must finish
        before the next chunk starts, so they never drift further apart than one chunk.
        """
        frame, opt = self._frame(), self.opt
        prog = path_progress([w.theta_deg for w in ws], [w.psi_deg for w in ws])
        chunk_deg = max(rate_deg_s * chunk_s, 1e-6)
        chunks: list[list[WaypointLike]] = [[ws[0]]]
        starts, ends = [0.0], []
        for w, p in zip(ws[1:], prog[1:], strict=True):
            chunks[-1].append(w)
            if p - starts[-1] >= chunk_deg - 1e-9:
                ends.append(float(p))
                chunks.append([w])
                starts.append(float(p))
        ends.append(float(prog[-1]))
        for chunk, p0, p1 in zip(chunks, starts, ends, strict=True):
            if len(chunk) < 2:
                continue
            dt = (p1 - p0) / rate_deg_s
            d_open = abs(chunk[-1].opening_mm - chunk[0].opening_mm)
            speed = max(d_open / max(dt, 1e-3), 1.0)
            grip = self._grip(chunk[-1].opening_mm, speed, opt.regrasp_force_n)
            stream = self._stream(primitive, chunk, rate_deg_s, frame)
            _, out = await together(stream, grip)
            if out.outcome == "stopped":
                raise ExecutiveError(
                    f"{primitive}: the gripper stopped at {out.width_mm:.1f} mm "
                    f"(planned {chunk[-1].opening_mm:.1f} mm)"
                )

    async def regrasp(self) -> None:
        """Step 7a: ψ → 90° − ε1 about A, the arm's stream and the opening coordinated
        (``_coordinated``, in chunks of ``regrasp_chunk_s``)."""
        ws = sorted(self._waypoints("regrasp"), key=lambda w: w.psi_deg)
        if len(ws) < 2:
            return
        opt = self.opt
        chunk_s = (
            opt.expedited_regrasp_chunk_s if self.sc.variants.expedited else opt.regrasp_chunk_s
        )
        await self._coordinated("regrasp", ws, self.sc.speeds.regrasp_deg_s, chunk_s)

    async def tilt2(self) -> None:
        """Step 7b: tilt again, θ → ε2 (the dry cell's spring push comes after it)."""
        ws = sorted(self._waypoints("tilt2"), key=lambda w: -w.theta_deg)
        await self._stream("tilt2", ws, self.sc.speeds.tilt_deg_s, self._frame())
        push = self.sc.variants.spring_push_mm
        if push > 0:
            # Push along the floor towards G to compress the spring; G moves with the part.
            frame = self._frame()
            self.log("spring push", push_mm=push)
            await self.watched(
                self._move_l(
                    self._shifted_here(-push * np.asarray(frame.floor_dir)),
                    self.sc.speeds.search_mm_s,
                )
            )
            self.learned.contact_frame = TaskFrame(
                origin=np.asarray(frame.origin) - push / 1e3 * np.asarray(frame.floor_dir),
                floor_dir=np.asarray(frame.floor_dir),
                wall_dir=np.asarray(frame.wall_dir),
            )

    async def tuck(self) -> None:
        """Step 7c: rotate about finger #2's tip until θ = 0 (lego: then the push-slide; a
        fixed-opening tuck with ``thresholds.tuck_soft_force_n`` is compliant: the dry cell's)."""
        ws = self._tuck_waypoints()
        frame, rate, opt = self._frame(), self.sc.speeds.tuck_deg_s, self.opt
        openings = [w.opening_mm for w in ws]
        if len(ws) >= 2 and max(openings) - min(openings) > opt.tuck_open_tol_mm:
            # A tuck that keeps finger #1 where it holds the part (the lego's: the planner's
            # fixed-grasp tuck) opens the fingers as B slides down finger #2, coordinated with
            # the arm's stream as in the regrasp.
            await self._coordinated("tuck", ws, rate, opt.regrasp_chunk_s)
        elif 0 < self.sc.thresholds.tuck_soft_force_n < self.sc.thresholds.max_force_n:
            await self._compliant_tuck(ws, frame)
        else:
            await self._stream("tuck", ws, rate, frame)
        slide = self.sc.variants.push_slide_mm
        if slide > 0:
            self.log("push-slide", slide_mm=slide)
            d = slide * np.asarray(frame.floor_dir) - self.opt.push_press_mm * np.asarray(
                frame.wall_dir
            )
            await self.watched(self._move_l(self._shifted_here(d), self.sc.speeds.search_mm_s))

    def _tuck_waypoints(self) -> list[WaypointLike]:
        """The tuck's waypoints (θ going down), from the path's waypoint before them: where
        tilt2 (or the regrasp) left the arm, the push along the floor included (it shifts the
        frame with the arm).

        The planner's tuck starts one step past that pose (the dry cell's at θ = 29°, ψ 41.5°,
        from 30°, 40°), so streamed from its first waypoint that step is left to the stream's
        join. Before joins were bounded in rotation it went in two servo periods (0.34 mm,
        ~0.5° of the tool in 4 ms): on the simulated dry cell with finger #2's friction at
        x1.1+ (mu_b >= 0.22) the wrist force went 6 -> 89 N within 30 ms, mostly along the
        fingers (B held on finger #2 instead of sliding down it). The bounded join
        (``join_poses``, the safety net of every stream) turns the tool at the tuck's rate
        but moves ψ faster than the plan's timing (1.5° in 0.05 s, not 0.15 s); from the
        previous waypoint the step is timed like every other (seed-1 dry cell trials 1, 5, 9,
        10, 14, 18, 20: tuck peak 26-30 N)."""
        ws = sorted(self._waypoints("tuck"), key=lambda w: -w.theta_deg)
        path = list(self.plan.path)
        first = next((i for i, w in enumerate(path) if w.primitive == "tuck"), 0)
        if ws and first > 0:
            ws.insert(0, path[first - 1])
        return ws

    async def _compliant_tuck(self, ws: Sequence[WaypointLike], frame: TaskFrame) -> None:
        """The fixed-opening tuck watched at ``thresholds.tuck_soft_force_n``: past it, stop,
        open the fingers ``tuck_relief_mm`` more and go on from ``tuck_backoff_deg`` before
        where the arm was (see ``CellOptions.tuck_relief_mm``)."""
        opt, rate = self.opt, self.sc.speeds.tuck_deg_s
        soft = self.sc.thresholds.tuck_soft_force_n
        rest, relief = list(ws), 0.0
        while len(rest) >= 2:
            last_try = relief + opt.tuck_relief_mm > opt.tuck_relief_max_mm + 1e-9
            try:
                await self._stream("tuck", rest, rate, frame, soft_n=None if last_try else soft)
                break
            except SoftForceLimit as e:
                # Where the stream had got to (its timing runs a little ahead of the arm).
                theta_now, _ = self.progress.angles(time.monotonic())
                self.progress.seg_t = ()
                await self.dev.arm.stop(self.accel_m_s2)
                back = theta_now + opt.tuck_backoff_deg
                k = max([i for i, w in enumerate(rest) if w.theta_deg >= back - 1e-9] or [0])
                rest = rest[k:]
                relief += opt.tuck_relief_mm
                width = ws[0].opening_mm + relief
                self.log(
                    "tuck: force relief",
                    force_n=e.force_n,
                    theta_deg=theta_now,
                    resume_theta_deg=rest[0].theta_deg,
                    opening_mm=width,
                )
                out = await self._grip(width, opt.grip_speed_mm_s, opt.regrasp_force_n)
                if out.outcome == "stopped" and out.width_mm < width - 1.0:
                    raise ExecutiveError(
                        f"tuck: the gripper stopped at {out.width_mm:.1f} mm "
                        f"(relief to {width:.1f} mm)"
                    ) from e
        self.learned.tuck_relief_mm = relief

    async def release(self) -> None:
        """Open the fingers, then retreat out of the hole."""
        last = self.plan.path[-1].opening_mm if self.plan.path else 0.0
        width = min(last + self.opt.release_margin_mm, self.sc.gripper.max_opening_mm)
        fast = self.sc.variants.expedited
        speed = self.opt.expedited_release_mm_s if fast else self.opt.grip_speed_mm_s
        await self._grip(width, speed, self.opt.grasp_force_n)
        self.learned.holding = False
        self.learned.released_at = time.monotonic()
        up = np.asarray(self._frame().wall_dir) * self.opt.retreat_mm
        await self._move_l(self._shifted_here(up), self.sc.speeds.approach_mm_s)

    async def retreat_up(self) -> None:
        """After an abort where it is safe: straight up (base +z), nothing else."""
        await self._move_l(
            self._shifted_here((0.0, 0.0, self.opt.retreat_mm)), self.sc.speeds.approach_mm_s
        )


PHASES: tuple[str, ...] = (
    "locate_part",
    "grasp",
    "locate_hole",
    "approach",
    "contact_g",
    "tilt",
    "regrasp",
    "tilt2",
    "tuck",
    "release",
)
