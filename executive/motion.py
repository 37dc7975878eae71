"""The motion layer under the procedure's steps: guarded moves, servo streams, coordinated
arm+gripper segments, force watching, linear moves within a time budget.

``Motion`` holds the devices, the scenario, the plan, the options and the profile the run
follows (``CellOptions.profile``: chosen once); ``sdi_hw.executive.procedure.Procedure`` is
the paper's steps on top of it. Every motion checks the arm's safety status first; a motion
past its time budget is a ``MotionTimeout`` naming it and where the arm is; a streamed or
force-watched motion stops at the scenario's force limit (``ForceLimitExceeded``).
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from sdi_hw.config.robotiq import GRIPPER_MODELS
from sdi_hw.config.task import Guard, Scenario
from sdi_hw.errors import SdiError
from sdi_hw.executive.errors import (
    ArmSafetyStop,
    ExecutiveError,
    ForceLimitExceeded,
    MotionTimeout,
    SoftForceLimit,
)
from sdi_hw.executive.guarded import GuardTrip, guarded_move, relieve, subscription
from sdi_hw.executive.options import CellOptions
from sdi_hw.executive.placed import GRAVITY_M_S2
from sdi_hw.executive.ports import Devices, PlanLike, WaypointLike, force_norm_n, slowed_by
from sdi_hw.executive.slider_time import slider_timeout
from sdi_hw.executive.telemetry import NullSink, RecordSink
from sdi_hw.executive.trajectory import (
    join_poses,
    knot_times,
    path_progress,
    plane_vector,
    resample,
    shift_in_plane,
    to_matrix,
    to_ur,
)
from sdi_hw.geometry import TaskFrame

#: Time a motion command may take beyond its planned duration before it counts as stuck:
#: covers the controller's blend and settle at the end of a stream or a linear move.
MOTION_MARGIN_S = 2.0
#: A force push's stiff axes: how far along (m) and about (rad) them the arm may deviate.
FORCE_HOLD_LIMITS = (0.05, 0.05, 0.3, 0.3, 0.3)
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
#: A stream's progress speeds up from rest and slows back to rest over this (s) at its ends
#: (``trajectory.knot_times``). Timed at a flat rate, a stream ended at full speed and its
#: closing ``stopl`` decelerated the arm along its last velocity: at 90 deg/s the tool turned
#: on past the path's end into the hole, and the controller's force limit stopped it (the
#: expedited card at twice its speed, δ0 30 mm: 5 protective stops in 5 trials, 30 ms into
#: tilt2's closing stop). 0.1 s is the servo lookahead: a real arm's lag behind the stream.
STREAM_RAMP_S = 0.1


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


class Motion:
    """The moves the procedure is made of, against the device ports, for one scenario and plan."""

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
        #: The profile this run follows (normal or expedited), chosen once.
        self.prof = self.opt.profile(scenario)
        self.sink = sink or NullSink()
        self.progress = Progress()
        #: Every guard's trip in this run (the fault's readings show them).
        self.trips: dict[str, GuardTrip] = {}
        self.accel_m_s2 = scenario.speeds.accel_mm_s2 / 1e3 * self.prof.accel_factor
        self.r_tool_sensor = Rotation.from_rotvec(self.opt.sensor_in_tool_rotvec).as_matrix()
        #: Gripper commands sent so far, and moves not yet ended.
        self.grip_commands = 0
        self.grip_in_flight = 0

    def log(self, message: str, **extra: Any) -> None:
        self.sink.write("/log", {"level": "info", "message": message, **extra})

    async def _grip(self, width_mm: float, speed_mm_s: float, force_n: float) -> Any:
        """A gripper move with speed and force clamped to the model's datasheet range (the
        driver refuses values outside it) and the width to the stroke; counted in
        ``grip_commands`` and ``grip_in_flight`` (the health watcher's part presence)."""
        spec = GRIPPER_MODELS[self.sc.gripper.model]
        lo_v, hi_v = spec.speed_range_mm_s
        lo_f, hi_f = spec.force_range_n
        width = min(max(width_mm, 0.0), self.sc.gripper.max_opening_mm)
        self.grip_commands += 1
        self.grip_in_flight += 1
        try:
            return await self.dev.gripper.move(
                width, min(max(speed_mm_s, lo_v), hi_v), min(max(force_n, lo_f), hi_f)
            )
        finally:
            self.grip_in_flight -= 1

    def _check_safety(self) -> None:
        fault = self.dev.arm.safety_fault()
        if fault is not None:
            raise ArmSafetyStop(f"arm reports {fault}")

    async def _move_l(self, t: np.ndarray, speed_mm_s: float) -> None:
        self._check_safety()
        here = np.asarray(self.dev.arm.tcp_pose()[:3], float)
        dist_mm = float(np.linalg.norm(t[:3, 3] - here)) * 1e3
        motion_s = dist_mm / speed_mm_s + 2 * speed_mm_s / 1e3 / self.accel_m_s2
        await self._within(
            self.dev.arm.move_l(to_ur(t), speed_mm_s / 1e3, self.accel_m_s2),
            motion_s + MOTION_MARGIN_S,
            f"linear move of {dist_mm:.1f} mm at {speed_mm_s:g} mm/s",
        )

    def slowdown(self) -> float:
        """How much longer than planned motions take now (the speed slider; ``slowed_by``)."""
        return slowed_by(self.dev.arm)

    async def _within(self, motion: Awaitable[Any], budget_s: float, what: str) -> Any:
        """``motion`` within ``budget_s`` at full speed (``slider_time``: the speed slider
        stretches it while it runs), else :class:`MotionTimeout` naming it and the arm."""
        t0 = time.monotonic()
        try:
            async with slider_timeout(self.slowdown, budget_s):
                return await motion
        except TimeoutError as exc:
            if isinstance(exc, SdiError):  # a driver's own, typed timeout says more
                raise
            raise MotionTimeout(
                f"{what} not done after {time.monotonic() - t0:.2f} s (budget {budget_s:.2f} s "
                f"at full speed); {self._where()}"
            ) from None

    def _where(self) -> str:
        """Where the arm is, for a timeout's message (the fault adds the last readings)."""
        try:
            tcp = np.asarray(self.dev.arm.tcp_pose()[:3], float) * 1e3
            return "TCP at (" + ", ".join(f"{v:.1f}" for v in tcp) + ") mm"
        except Exception as exc:  # a dead link must not hide the timeout itself
            return f"TCP unknown ({type(exc).__name__})"

    async def force_push(
        self, direction: ArrayLike, normal: ArrayLike, push_mm: float, force_n: float
    ) -> float:
        """Push along ``direction`` (base, a unit vector) in force mode, compliant along it
        alone and pushing with ``force_n``, until the TCP has gone ``push_mm``; the arm is
        stopped (and force mode ended) on every way out. Returns the millimetres gone.

        Against a spring whose position is known only to the contact search's accuracy, the
        arm presses no harder than ``force_n`` wherever the spring is, and the distance
        gone is measured, not assumed. ``normal`` (the task plane's) fixes the task frame's
        z; its other axes are held stiff. A spring that holds ``force_n`` short of
        ``push_mm`` is a ``MotionTimeout`` naming how far it got."""
        self._check_safety()
        x = np.asarray(direction, float)
        z = np.asarray(normal, float)
        here = np.asarray(self.dev.arm.tcp_pose()[:3], float)
        rot = Rotation.from_matrix(np.column_stack([x, np.cross(z, x), z])).as_rotvec()
        speed_mm_s = self.sc.speeds.search_mm_s
        budget = (push_mm / speed_mm_s) * slowed_by(self.dev.arm) + MOTION_MARGIN_S

        def gone_mm() -> float:
            return float((np.asarray(self.dev.arm.tcp_pose()[:3]) - here) @ x) * 1e3

        t0 = time.monotonic()
        await self.dev.arm.force_mode(
            [force_n, 0.0, 0.0, 0.0, 0.0, 0.0],
            [1, 0, 0, 0, 0, 0],
            time_s=budget,
            frame=[*here, *rot],
            limits=[speed_mm_s / 1e3, *FORCE_HOLD_LIMITS],
            damping=self.opt.force_damping,
        )
        try:
            with subscription(self.dev.ft) as stream:  # paced by the wrench stream
                async for _ in stream:
                    if gone_mm() >= push_mm:
                        break
                    if time.monotonic() - t0 > budget:
                        raise MotionTimeout(
                            f"force push of {push_mm:g} mm at {force_n:g} N: "
                            f"{gone_mm():.1f} mm gone after {time.monotonic() - t0:.2f} s "
                            f"(budget {budget:.2f} s); {self._where()}"
                        )
                else:
                    raise ExecutiveError("the wrench stream ended during a force push")
        finally:
            # a stop ends force mode and holds the arm where it is
            await self.dev.arm.stop(self.accel_m_s2)
        moved = gone_mm()
        self.log("force push", mm=round(moved, 3), s=round(time.monotonic() - t0, 3))
        return moved

    def _shifted_here(self, d_base_mm: ArrayLike) -> np.ndarray:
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
        move_plane: ArrayLike,
        travel_mm: float,
        speed_mm_s: float,
        frame: TaskFrame | None,
        tare: bool = True,
        relieve_press: bool = False,
        expected_mm: float | None = None,
        part_hangs: bool = False,
    ) -> GuardTrip:
        """A guarded move along a task-plane direction (or a base one when frame is None);
        ``relieve_press``: then back off until the reading is down to the threshold;
        ``expected_mm``: where the camera's sighting puts the contact; the stretch up to the
        profile's ``search_margin_mm`` short of it goes at its ``search_fast_mm_s``;
        ``part_hangs``: the part hangs free at the tare, its weight is watched
        (``guarded_move``)."""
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
            fast_mm=0.0 if expected_mm is None else expected_mm - self.prof.search_margin_mm,
            fast_speed_mm_s=self.prof.search_fast_mm_s,
            part_weight_n=self.sc.part.mass_kg * GRAVITY_M_S2 if part_hangs else None,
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
        self.trips[name] = trip
        self.log(f"guard {name} tripped", value_n=trip.value_n, travelled_mm=trip.travelled_mm)
        return trip

    async def _stream(
        self,
        primitive: str,
        ws: Sequence[WaypointLike],
        rate_deg_s: float,
        frame: TaskFrame,
        offset_mm: tuple[float, float] = (0.0, 0.0),
        soft_n: float | None = None,
        ramp: bool = True,
    ) -> None:
        """Stream the arm along waypoints, neither θ nor ψ faster than ``rate_deg_s``
        (``path_progress``), from rest to rest (``ramp``: ``STREAM_RAMP_S``; a regrasp
        chunk's gripper sets its pace instead), force-watched (``soft_n``: see
        :meth:`_watch_force`)."""
        if len(ws) < 2:
            return
        mats = [shift_in_plane(self.plan.tcp_pose(w, frame), frame, *offset_mm) for w in ws]
        prog = path_progress([w.theta_deg for w in ws], [w.psi_deg for w in ws])
        ramp_s = STREAM_RAMP_S if ramp else 0.0
        ts, poses = resample(mats, prog, rate_deg_s, self.dev.arm.servo_period_s, ramp_s)
        if not poses:
            return
        knots = knot_times(prog, rate_deg_s, ramp_s)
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
        knots: Iterable[float],
        thetas: Iterable[float],
        psis: Iterable[float],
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

    async def _coordinated(
        self,
        primitive: str,
        ws: Sequence[WaypointLike],
        rate_deg_s: float,
        chunk_s: float,
        frame: TaskFrame,
    ) -> None:
        """Stream the arm and open the gripper along the planned openings, together.

        (``Procedure._together`` streams it continuously instead where the options say so.)
        The path (in its order) is cut into chunks of at least ``chunk_s`` (timed as
        ``_stream`` times them: ``path_progress``); in each chunk the arm streams its poses
        while the gripper moves to the chunk's last planned opening, and both must finish
        before the next chunk starts, so they never drift further apart than one chunk.
        """
        opt = self.opt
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
            stream = self._stream(primitive, chunk, rate_deg_s, frame, ramp=False)
            _, out = await together(stream, grip)
            if out.outcome == "stopped":
                raise ExecutiveError(
                    f"{primitive}: the gripper stopped at {out.width_mm:.1f} mm "
                    f"(planned {chunk[-1].opening_mm:.1f} mm)"
                )
