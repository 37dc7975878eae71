"""Where the executive's record goes: a sink Protocol, command logging around the devices, and
the background taps that copy every wrench sample and TCP pose into the record.

Device wrappers implement the same ports, so the procedure cannot send a command that is not
recorded on ``/commands``.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import AsyncIterator, Sequence
from typing import Any, Protocol

from executive.ports import (
    ArmPort,
    Devices,
    ForceSensorPort,
    GripOutcome,
    GripperPort,
    Pose,
    Sighting,
    VisionPort,
    VisionTarget,
    WrenchSample,
)

#: TCP pose sampling for the record: 50 Hz shows every motion phase without flooding the file
#: (the arm's own 125/500 Hz stream is the driver's business).
POSE_PERIOD_S = 0.02


class RecordSink(Protocol):
    """Accepts one JSON-able message for a topic; must never block the event loop."""

    def write(
        self, topic: str, payload: dict[str, Any], log_time_ns: int | None = None
    ) -> None: ...


class NullSink:
    """A sink that drops everything (runs without a record)."""

    def write(self, topic: str, payload: dict[str, Any], log_time_ns: int | None = None) -> None:
        return None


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

    async def move_l(self, pose: Pose, speed_m_s: float, accel_m_s2: float) -> None:
        self._cmd("move_l", pose=_floats(pose), speed_m_s=speed_m_s, accel_m_s2=accel_m_s2)
        await self._inner.move_l(pose, speed_m_s, accel_m_s2)

    async def speed_l(self, velocity: Sequence[float], accel_m_s2: float) -> None:
        self._cmd("speed_l", velocity=_floats(velocity), accel_m_s2=accel_m_s2)
        await self._inner.speed_l(velocity, accel_m_s2)

    async def servo_path(self, poses: Sequence[Pose], dt_s: float) -> None:
        self._cmd(
            "servo_path",
            n=len(poses),
            dt_s=dt_s,
            first=_floats(poses[0]) if poses else [],
            last=_floats(poses[-1]) if poses else [],
        )
        await self._inner.servo_path(poses, dt_s)

    async def stop(self, decel_m_s2: float) -> None:
        self._cmd("stop", decel_m_s2=decel_m_s2)
        await self._inner.stop(decel_m_s2)


class LoggedGripper:
    """A ``GripperPort`` that records every command and every move's outcome."""

    def __init__(self, inner: GripperPort, sink: RecordSink) -> None:
        self._inner, self._sink = inner, sink

    async def activate(self) -> None:
        self._sink.write("/commands", {"device": "gripper", "command": "activate", "args": {}})
        await self._inner.activate()

    async def move(self, width_mm: float, speed_mm_s: float, force_n: float) -> GripOutcome:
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
            {"end": out.end, "width_mm": float(out.width_mm), "object": out.object_detected},
        )
        return out

    async def stop(self) -> None:
        self._sink.write("/commands", {"device": "gripper", "command": "stop", "args": {}})
        await self._inner.stop()


class LoggedForceSensor:
    """A ``ForceSensorPort`` that records the tare command."""

    def __init__(self, inner: ForceSensorPort, sink: RecordSink) -> None:
        self._inner, self._sink = inner, sink

    def latest(self) -> WrenchSample | None:
        return self._inner.latest()

    def samples(self) -> AsyncIterator[WrenchSample]:
        return self._inner.samples()

    async def tare(self) -> None:
        self._sink.write("/commands", {"device": "ft300", "command": "tare", "args": {}})
        await self._inner.tare()


class LoggedVision:
    """A ``VisionPort`` that records each request and what was seen."""

    def __init__(self, inner: VisionPort, sink: RecordSink) -> None:
        self._inner, self._sink = inner, sink

    async def locate(self, target: VisionTarget, timeout_s: float) -> Sighting | None:
        self._sink.write(
            "/commands",
            {"device": "camera", "command": "locate", "args": {"target": target}},
        )
        s = await self._inner.locate(target, timeout_s)
        self._sink.write(
            "/camera/sighting",
            {
                "target": target,
                "seen": s is not None,
                "pose": [] if s is None else [float(v) for v in s.pose.ravel()],
            },
        )
        return s


def logged(devices: Devices, sink: RecordSink) -> Devices:
    """The same devices, with every command recorded on ``sink``."""
    return Devices(
        arm=LoggedArm(devices.arm, sink),
        gripper=LoggedGripper(devices.gripper, sink),
        ft=LoggedForceSensor(devices.ft, sink),
        vision=LoggedVision(devices.vision, sink),
    )


def wrench_payload(s: WrenchSample) -> dict[str, Any]:
    fx, fy, fz = s.force_n
    tx, ty, tz = s.torque_nm
    return {"t_s": s.t_s, "fx": fx, "fy": fy, "fz": fz, "tx": tx, "ty": ty, "tz": tz}


async def tap_wrench(ft: ForceSensorPort, sink: RecordSink) -> None:
    """Copy every wrench sample into the record until cancelled (or the stream fails)."""
    try:
        stream = ft.samples()
        async with contextlib.aclosing(stream):  # type: ignore[type-var]
            async for s in stream:
                sink.write("/ft300/wrench", wrench_payload(s))
    except asyncio.CancelledError:
        raise
    except Exception as exc:  # the procedure's own guards report the failure; log it here
        sink.write("/log", {"level": "warning", "message": f"wrench tap ended: {exc!r}"})


async def tap_pose(arm: ArmPort, sink: RecordSink, period_s: float = POSE_PERIOD_S) -> None:
    """Sample the TCP pose into the record at a fixed period until cancelled."""
    next_t = time.monotonic()
    while True:
        pose = arm.tcp_pose()
        sink.write("/ur/tcp_pose", {"t_s": time.monotonic(), "pose": _floats(pose)})
        next_t += period_s
        await asyncio.sleep(max(0.0, next_t - time.monotonic()))
