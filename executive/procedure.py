"""The paper's procedure (Section V-C, steps 1–7, and its variants), one coroutine a step.

Each public coroutine is one state's work; the state machine (``sdi_hw.executive.machine``)
runs it in the state's ``on_enter`` so an abort or the state's deadline cancels it between
awaits. The moves they are made of (guarded searches, servo streams, the coordinated regrasp)
are the motion layer's (``sdi_hw.executive.motion``); the profile (normal or expedited) was
chosen once, there. The procedure keeps what earlier steps learned (the part's top edge, the
hole's frame corrected at contact G) so later steps — and a retry — can use it.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sdi_hw.config.task import Scenario
from sdi_hw.executive.errors import (
    ExecutiveError,
    NoObjectInGripper,
    NotSeen,
    SoftForceLimit,
)
from sdi_hw.executive.guards import require_object, require_sighting
from sdi_hw.executive.motion import Motion, together
from sdi_hw.executive.options import CellOptions
from sdi_hw.executive.placed import (
    RETREAT_SAMPLES,
    Verdict,
    pocket_verdict,
    retreat_bound_n,
    retreat_change_n,
    with_retreat,
)
from sdi_hw.executive.ports import Devices, PlanLike, WaypointLike
from sdi_hw.executive.streamed import follow_openings, monotone
from sdi_hw.executive.telemetry import RecordSink
from sdi_hw.executive.trajectory import shift_in_plane
from sdi_hw.geometry import TaskFrame, invert, se3
from sdi_hw.run_states import PHASES as PHASES  # the phases are this procedure's steps

#: Before the retreat's last force samples: the tool's own swing after the stop (s).
RETREAT_SETTLE_S = 0.1
#: The open fingers are lifted this much (mm; beyond a push-slide's press) before the
#: retreat's first force sample. An opening finger may press on the floor or a lip: the lid's,
#: 17-34 N along the tool in 2 of 20 Table I trials (session 15), gone within the
#: retreat's first millimetre, which read as the part coming up with the fingers (and the
#: arm's positioning error, ± 0.1 mm, and the pad's give).
OPEN_CLEAR_MM = 1.0
#: For the retreat's force samples (s): ten at 100 Hz, with room for a busy host.
FORCE_SAMPLES_TIMEOUT_S = 2.0


@dataclass
class Learned:
    """What earlier phases found out, for later phases and retries."""

    part_pose: np.ndarray | None = None
    top_edge_tcp: list[float] | None = None
    grasp_tcp: list[float] | None = None
    holding: bool = False
    #: When the hold began (monotonic), and the gripper commands sent up to then.
    held_at: float = 0.0
    hold_commands: int = 0
    frame: TaskFrame | None = None
    contact_frame: TaskFrame | None = None
    released_at: float | None = None
    #: How far the compliant tuck opened the fingers beyond the plan (mm).
    tuck_relief_mm: float = 0.0
    #: The wrist force's change over the retreat after the release and its noise (N; None:
    #: not measured).
    retreat_change_n: tuple[float, float] | None = None
    #: The last look's verdict (``sdi_hw.executive.placed``); None until it was taken.
    verdict: Verdict | None = None


class Procedure(Motion):
    """The insertion's steps against the device ports, for one scenario and plan."""

    def __init__(
        self,
        devices: Devices,
        scenario: Scenario,
        plan: PlanLike,
        options: CellOptions | None = None,
        sink: RecordSink | None = None,
    ) -> None:
        super().__init__(devices, scenario, plan, options, sink)
        self.learned = Learned()

    # --- what the plan and the earlier steps say ------------------------------------------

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

    # --- the steps (Section V-C) ----------------------------------------------------------

    async def locate_part(self) -> None:
        """Step 1: the part's pose from the camera (it stands in its holder, not in the
        fingers: a retry from here starts with the part put back)."""
        self.learned.holding = False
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
        # Closed fingers make a flat pad for the edge search: they close on the way there.
        await together(
            self._move_l(above, sp.travel_mm_s),
            self._grip(0.0, opt.grip_speed_mm_s, opt.grasp_force_n),
        )
        trip = await self._guarded(
            "edge_search",
            self.sc.thresholds.edge_search,
            -up,
            opt.edge_clearance_mm + opt.edge_search_extra_mm,
            sp.search_mm_s,
            frame=None,
            relieve_press=True,
            expected_mm=opt.edge_clearance_mm,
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
        await self._grip(width, opt.open_speed_mm_s, opt.grasp_force_n)
        await self._move_l(grasp_at, sp.approach_mm_s)
        out = await self._grip(0.0, opt.grip_speed_mm_s, opt.grasp_force_n)
        require_object(out, "grasp")
        if opt.grasp_settle_s > 0:
            await asyncio.sleep(opt.grasp_settle_s)
        self.learned.holding = True
        self.learned.held_at = time.monotonic()
        self.learned.hold_commands = self.grip_commands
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
        """Where the part's lower tip is at the approach, from G: along the floor, above it."""
        h, prof = self.sc.hole, self.prof
        return (min(prof.approach_offset_mm, h.floor_mm / 2), h.depth_mm + prof.clearance_mm)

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
        transit = vertical.copy()
        transit[2, 3] += self.opt.transit_mm / 1e3
        if self.dev.arm.tcp_pose()[2] < transit[2, 3]:
            # Below the transit height (a retry may start in the hole): out of the hole along
            # its normal, then up to that height. From the hole's view, or the part lifted out
            # of its holder to it, the arm goes over at once.
            depth = self.sc.hole.depth_mm + self.opt.clearance_mm
            await self._move_l(
                self._shifted_here(np.asarray(frame.wall_dir) * depth), sp.approach_mm_s
            )
            lift = max(0.0, (transit[2, 3] - self.dev.arm.tcp_pose()[2]) * 1e3)
            await self._move_l(self._shifted_here((0.0, 0.0, lift)), sp.travel_mm_s)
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
        await self._guarded(
            "contact_down",
            th.contact_down,
            (0.0, -1.0, 0.0),
            off_y + opt.contact_extra_mm,
            sp.search_mm_s,
            frame,
            relieve_press=True,
            expected_mm=off_y,
            part_hangs=True,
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
            expected_mm=off_x,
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

    async def regrasp(self) -> None:
        """Step 7a: ψ → 90° − ε1 about A, the arm's stream and the opening coordinated
        (``_together``: in chunks of the profile's ``regrasp_chunk_s``, or one stream)."""
        ws = sorted(self._waypoints("regrasp"), key=lambda w: w.psi_deg)
        if len(ws) < 2:
            return
        rate = self.sc.speeds.regrasp_deg_s
        await self._together("regrasp", ws, rate, self.prof.regrasp_chunk_s, self._frame())

    async def tilt2(self) -> None:
        """Step 7b: tilt again, θ → ε2 (the dry cell's spring push comes after it)."""
        ws = sorted(self._waypoints("tilt2"), key=lambda w: -w.theta_deg)
        await self._stream("tilt2", ws, self.sc.speeds.tilt_deg_s, self._frame())
        push, push_n = self.sc.variants.spring_push_mm, self.sc.variants.spring_push_force_n
        if push > 0:
            # Push along the floor towards G to compress the spring; G moves with the part.
            frame = self._frame()
            towards_g = -np.asarray(frame.floor_dir, float)
            self.log("spring push", push_mm=push, force_n=push_n or None)
            if push_n > 0:
                push = await self.watched(self.force_push(towards_g, frame.normal, push, push_n))
            else:
                await self.watched(
                    self._move_l(self._shifted_here(push * towards_g), self.sc.speeds.search_mm_s)
                )
            self.learned.contact_frame = TaskFrame(
                origin=np.asarray(frame.origin) + push / 1e3 * towards_g,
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
            await self._together("tuck", ws, rate, opt.regrasp_chunk_s, frame)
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

    async def _together(
        self, primitive: str, ws: Sequence[WaypointLike], rate: float, chunk_s: float, f: TaskFrame
    ) -> None:
        """Arm and fingers along ``ws``: one stream (``streamed``) or chunks (``_coordinated``)."""
        if self.prof.regrasp_continuous and monotone([w.opening_mm for w in ws]):
            await follow_openings(self, primitive, ws, rate, f)
        else:
            await self._coordinated(primitive, ws, rate, chunk_s, f)

    async def release(self) -> None:
        """Open the fingers, then retreat out of the hole, the wrist force averaged at both
        ends of the retreat (a pure translation: only a load on the fingers changes it)."""
        last = self.plan.path[-1].opening_mm if self.plan.path else 0.0
        width = min(last + self.opt.release_margin_mm, self.sc.gripper.max_opening_mm)
        self.learned.verdict, self.learned.retreat_change_n = None, None
        await self._grip(width, self.prof.release_mm_s, self.opt.grasp_force_n)
        self.learned.holding = False
        self.learned.released_at = time.monotonic()
        up = np.asarray(self._frame().wall_dir)
        # A finger left pressing on the floor (the push-slide's end, 1-19 N on the lego; the
        # opening itself, on the lid) would read on the retreat as a load leaving the fingers,
        # the part coming up with them. The fingers are open: lift them off it first.
        lift = self._press_left_mm()
        await self._move_l(self._shifted_here(up * lift), self.sc.speeds.search_mm_s)
        await asyncio.sleep(RETREAT_SETTLE_S)
        before = await self._forces(RETREAT_SAMPLES)
        rest = up * (self.opt.retreat_mm - lift)
        await self._move_l(self._shifted_here(rest), self.sc.speeds.approach_mm_s)
        await asyncio.sleep(RETREAT_SETTLE_S)
        after = await self._forces(RETREAT_SAMPLES)
        self.learned.retreat_change_n = retreat_change_n(before, after)

    def _press_left_mm(self) -> float:
        """How far (mm) to lift the open fingers before the retreat's first force sample:
        ``OPEN_CLEAR_MM``, and the push-slide's press where there was one."""
        press = self.opt.push_press_mm if self.sc.variants.push_slide_mm > 0 else 0.0
        return min(max(press, 0.0) + OPEN_CLEAR_MM, self.opt.retreat_mm)

    async def _forces(self, n: int) -> list[tuple[float, float, float]]:
        """The next ``n`` wrist force samples (N, sensor frame)."""
        out: list[tuple[float, float, float]] = []
        sub = self.dev.ft.subscribe()
        try:
            async with asyncio.timeout(FORCE_SAMPLES_TIMEOUT_S):
                while len(out) < n:
                    f = (await anext(sub)).force
                    out.append((float(f[0]), float(f[1]), float(f[2])))
        finally:
            sub.close()
        return out

    async def verify(self) -> None:
        """The last look: the part and the hole from the same frames of the hole's view, and
        the retreat's wrench, say whether the part lies in its pocket (``learned.verdict``;
        not confirmed, the run ends ``unverified``)."""
        async with asyncio.timeout(self.opt.vision_timeout_s):
            part, hole = await self.dev.vision.locate_placed()
        verdict = pocket_verdict(
            self.sc,
            hole.t_base_body if hole.seen else None,
            part.t_base_body if part.seen else None,
        )
        change, noise = self.learned.retreat_change_n or (None, 0.0)
        bound = retreat_bound_n(self.sc, noise)
        self.learned.verdict = with_retreat(verdict, change, bound)
        v = self.learned.verdict
        self.log(
            "verified: in the pocket" if v.confirmed else f"unverified: {v.reason}",
            **v.measured,
        )

    async def retreat_up(self) -> None:
        """After an abort where it is safe: straight up (base +z), nothing else."""
        await self._move_l(
            self._shifted_here((0.0, 0.0, self.opt.retreat_mm)), self.sc.speeds.approach_mm_s
        )
