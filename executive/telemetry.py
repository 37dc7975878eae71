"""Where the executive's record goes: a sink Protocol, command logging around the devices, and
the background taps that copy every wrench sample and TCP pose into the record.

Device wrappers implement the same ports, so the procedure cannot send a command that is not
recorded on ``/commands``.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable, Sequence
from typing import Any, Protocol

import numpy as np

from sdi_hw.executive.ports import (
    ArmPort,
    Devices,
    ForceSensorPort,
    GripOutcomeLike,
    GripperPort,
    GuardResultLike,
    LocatedLike,
    Pose,
    SubscriptionLike,
    VisionPort,
    WrenchLike,
)

#: TCP pose sampling for the record: 50 Hz shows every motion phase without flooding the file
#: (the arm's own 125/500 Hz stream is the driver's business).
POSE_PERIOD_S = 0.02


#: Pause after a wrench-stream error before the tap reads on (the driver reports each stale
#: or link-lost episode once, then resumes with new samples).
TAP_RETRY_S = 0.05


class RecordSink(Protocol):
    """Accepts one JSON-able message for a topic; must never block the event loop."""

    def write(
        self, topic: str, payload: dict[str, Any], log_time_ns: int | None = None
    ) -> None: ...


class NullSink:
    """A sink that drops everything (runs without a record)."""

    def write(self, topic: str, payload: dict[str, Any], log_time_ns: int | None = None) -> None:
        return None


class TeeSink:
    """Writes every message to each of several sinks (the record and a live view, say)."""

    def __init__(self, *sinks: RecordSink) -> None:
        self.sinks = sinks

    def write(self, topic: str, payload: dict[str, Any], log_time_ns: int | None = None) -> None:
        for s in self.sinks:
            s.write(topic, payload, log_time_ns)


def _floats(v: Sequence[float]) -> list[float]:
    return [float(x) for x in v]


class LoggedArm:
    """An ``ArmPort`` that records every command before sending it."""

    def __init__(self, inner: ArmPort, sink: RecordSink) -> None:
        self._inner, self._sink = inner, sink

    def _cmd(self, name: str, **args: Any) -> None:
        self._sink.write("/commands", {"device": "arm", "command": name, "args": args})

    def tcp_pose(self) -> Pose:
        return self._inner.tcp_pose()

    def safety_fault(self) -> str | None:
        return self._inner.safety_fault()

    async def restart_if_stopped(self) -> bool:
        self._cmd("restart_if_stopped")
        return await self._inner.restart_if_stopped()

    @property
    def servo_period_s(self) -> float:
        return self._inner.servo_period_s

    def speed_fraction(self) -> float:
        return self._inner.speed_fraction()

    async def move_l(self, pose: Pose, speed_m_s: float, accel_m_s2: float) -> Any:
        self._cmd("move_l", pose=_floats(pose), speed_m_s=speed_m_s, accel_m_s2=accel_m_s2)
        return await self._inner.move_l(pose, speed_m_s, accel_m_s2)

    async def move_until(
        self,
        direction: Sequence[float],
        speed_m_s: float,
        samples: Any,
        condition: Callable[[Any], bool],
        *,
        max_distance_m: float,
        accel_m_s2: float,
    ) -> GuardResultLike:
        self._cmd(
            "move_until",
            direction=_floats(direction),
            speed_m_s=speed_m_s,
            max_distance_m=max_distance_m,
            accel_m_s2=accel_m_s2,
        )
        return await self._inner.move_until(
            direction,
            speed_m_s,
            samples,
            condition,
            max_distance_m=max_distance_m,
            accel_m_s2=accel_m_s2,
        )

    async def servo_path(self, poses: Sequence[Pose]) -> Any:
        self._cmd(
            "servo_path",
            n=len(poses),
            period_s=self._inner.servo_period_s,
            first=_floats(poses[0]) if poses else [],
            last=_floats(poses[-1]) if poses else [],
        )
        return await self._inner.servo_path(poses)

    async def servo_follow(self, next_pose: Callable[[], Pose | None], limit_s: float) -> Any:
        self._cmd("servo_follow", period_s=self._inner.servo_period_s, limit_s=limit_s)
        return await self._inner.servo_follow(next_pose, limit_s)

    async def stop(self, decel_m_s2: float) -> Any:
        self._cmd("stop", decel_m_s2=decel_m_s2)
        return await self._inner.stop(decel_m_s2)

    async def force_mode(
        self,
        wrench: Sequence[float],
        selection: Sequence[int],
        *,
        time_s: float,
        frame: Sequence[float],
        limits: Sequence[float],
        damping: float,
    ) -> Any:
        self._cmd(
            "force_mode",
            wrench=_floats(wrench),
            selection=[int(s) for s in selection],
            time_s=time_s,
            frame=_floats(frame),
            limits=_floats(limits),
            damping=damping,
        )
        return await self._inner.force_mode(
            wrench, selection, time_s=time_s, frame=frame, limits=limits, damping=damping
        )

    async def end_force_mode(self) -> Any:
        self._cmd("end_force_mode")
        return await self._inner.end_force_mode()


class LoggedGripper:
    """A ``GripperPort`` that records every command and every move's outcome."""

    def __init__(self, inner: GripperPort, sink: RecordSink) -> None:
        self._inner, self._sink = inner, sink

    async def move(self, width_mm: float, speed_mm_s: float, force_n: float) -> GripOutcomeLike:
        self._sink.write(
            "/commands",
            {
                "device": "gripper",
                "command": "move",
                "args": {"width_mm": width_mm, "speed_mm_s": speed_mm_s, "force_n": force_n},
            },
        )
        out = await self._inner.move(width_mm, speed_mm_s, force_n)
        self._sink.write(
            "/gripper/status",
            {
                "end": str(out.outcome),
                "width_mm": float(out.width_mm),
                "object": bool(out.object_detected),
            },
        )
        return out

    async def aim(self, width_mm: float, speed_mm_s: float, force_n: float) -> GripOutcomeLike:
        out = await self._inner.aim(width_mm, speed_mm_s, force_n)
        self._sink.write(
            "/gripper/aim",
            {
                "target_mm": float(width_mm),
                "speed_mm_s": float(speed_mm_s),
                "force_n": float(force_n),
                "end": str(out.outcome),
                "width_mm": float(out.width_mm),
            },
        )
        return out

    async def stop(self) -> Any:
        self._sink.write("/commands", {"device": "gripper", "command": "stop", "args": {}})
        return await self._inner.stop()


class LoggedForceSensor:
    """A ``ForceSensorPort`` that records the tare command."""

    def __init__(self, inner: ForceSensorPort, sink: RecordSink) -> None:
        self._inner, self._sink = inner, sink

    @property
    def latest(self) -> WrenchLike | None:
        return self._inner.latest

    def subscribe(self) -> SubscriptionLike:
        return self._inner.subscribe()

    async def tare(self) -> Any:
        self._sink.write("/commands", {"device": "ft300", "command": "tare", "args": {}})
        return await self._inner.tare()


class LoggedVision:
    """A ``VisionPort`` that records each request and what was seen."""

    def __init__(self, inner: VisionPort, sink: RecordSink) -> None:
        self._inner, self._sink = inner, sink

    async def _locate(self, target: str, call: Callable[[], Awaitable[LocatedLike]]) -> LocatedLike:
        self._sink.write(
            "/commands", {"device": "camera", "command": f"locate_{target}", "args": {}}
        )
        s = await call()
        self._sighting(target, s)
        return s

    def _sighting(self, target: str, s: LocatedLike) -> None:
        pose = s.t_base_body
        self._sink.write(
            "/camera/sighting",
            {
                "target": target,
                "seen": bool(s.seen),
                "reason": str(s.reason),
                "pose": [] if pose is None else [float(v) for v in np.asarray(pose).ravel()],
            },
        )

    async def locate_part(self) -> LocatedLike:
        return await self._locate("part", self._inner.locate_part)

    async def locate_hole(self) -> LocatedLike:
        return await self._locate("hole", self._inner.locate_hole)

    async def locate_placed(self) -> tuple[LocatedLike, LocatedLike]:
        self._sink.write("/commands", {"device": "camera", "command": "locate_placed", "args": {}})
        part, hole = await self._inner.locate_placed()
        self._sighting("placed_part", part)
        self._sighting("placed_hole", hole)
        return part, hole


def logged(devices: Devices, sink: RecordSink) -> Devices:
    """The same devices, with every command recorded on ``sink``."""
    return Devices(
        arm=LoggedArm(devices.arm, sink),
        gripper=LoggedGripper(devices.gripper, sink),
        ft=LoggedForceSensor(devices.ft, sink),
        vision=LoggedVision(devices.vision, sink),
        health=devices.health,
    )


def wrench_payload(s: WrenchLike) -> dict[str, Any]:
    fx, fy, fz = (float(v) for v in s.force)
    tx, ty, tz = (float(v) for v in s.torque)
    return {"t_s": float(s.t_host), "fx": fx, "fy": fy, "fz": fz, "tx": tx, "ty": ty, "tz": tz}


async def tap_wrench(ft: ForceSensorPort, sink: RecordSink) -> None:
    """Copy every wrench sample into the record until cancelled (or the stream fails)."""
    sub = ft.subscribe()
    try:
        while True:
            try:
                s = await anext(sub)
            except StopAsyncIteration:
                return
            except Exception as exc:  # stale data, link lost: the guards act on it; log it
                sink.write("/log", {"level": "warning", "message": f"wrench stream: {exc!r}"})
                await asyncio.sleep(TAP_RETRY_S)
                continue
            sink.write("/ft300/wrench", wrench_payload(s))
    finally:
        sub.close()


async def tap_pose(arm: ArmPort, sink: RecordSink, period_s: float = POSE_PERIOD_S) -> None:
    """Sample the TCP pose into the record at a fixed period until cancelled (a stale state
    stream is logged once per episode and skipped, not fatal)."""
    next_t = time.monotonic()
    failing = False
    while True:
        try:
            pose = arm.tcp_pose()
        except Exception as exc:
            if not failing:
                sink.write("/log", {"level": "warning", "message": f"TCP pose: {exc!r}"})
            failing = True
        else:
            failing = False
            sink.write("/ur/tcp_pose", {"t_s": time.monotonic(), "pose": _floats(pose)})
        next_t += period_s
        await asyncio.sleep(max(0.0, next_t - time.monotonic()))
