"""Connection settings and motion limits for the UR arm."""

from __future__ import annotations

from typing import Annotated, Literal

import msgspec

Port = Annotated[int, msgspec.Meta(ge=1, le=65535)]
#: The arms the driver has kinematics for (UR10: the CB3 one; the others e-Series).
ArmModelName = Literal["UR3e", "UR5e", "UR10e", "UR16e", "UR10"]
Range = tuple[float, float]


#: The nominal TCP: the fingertips' midpoint 212 mm out along the flange axis (FT 300, its
#: coupling and a 2F-85 with its standard fingertips).
NOMINAL_TCP = (0.0, 0.0, 0.212, 0.0, 0.0, 0.0)


class Workspace(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """An axis-aligned box in the robot base frame (metres) that every TCP target must lie in.

    An axis left out is the arm's own: ±reach in x and y, [−0.2, reach + 0.1] in z (for a
    UR10e or UR10, reach 1.3 m: [−1.3, 1.3], [−1.3, 1.3], [−0.2, 1.4]).
    """

    x: Range | None = None
    y: Range | None = None
    z: Range | None = None


class URLimits(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """Bounds checked before any motion command is sent."""

    max_tcp_speed_m_s: Annotated[float, msgspec.Meta(gt=0, le=3.0)] = 0.25
    max_tcp_accel_m_s2: Annotated[float, msgspec.Meta(gt=0, le=15.0)] = 1.2
    max_joint_speed_rad_s: Annotated[float, msgspec.Meta(gt=0, le=3.2)] = 1.0
    max_joint_accel_rad_s2: Annotated[float, msgspec.Meta(gt=0, le=40.0)] = 2.0
    move_timeout_s: Annotated[float, msgspec.Meta(gt=0, le=600)] = 30.0
    #: Longest time limit a single speedl (or guarded move) may run before the program stops it.
    max_speedl_time_s: Annotated[float, msgspec.Meta(gt=0, le=60)] = 10.0
    workspace: Workspace = Workspace()


class URConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """Where the controller is, which interfaces to use and how fast to stream."""

    host: str = "127.0.0.1"
    #: The arm; the driver refuses a controller that reports another. Left out: the driver
    #: takes the one the controller reports (its kinematics and workspace follow it).
    model: ArmModelName | None = None
    rtde_port: Port = 30004
    primary_port: Port = 30001
    secondary_port: Port = 30002
    realtime_port: Port = 30003
    dashboard_port: Port = 29999
    frequency_hz: Annotated[float, msgspec.Meta(gt=0, le=500)] = 500.0
    #: The control program's heartbeat watchdog (the arm stops when the PC is quiet this long).
    watchdog_s: Annotated[float, msgspec.Meta(gt=0, le=1.0)] = 0.1
    connect_timeout_s: Annotated[float, msgspec.Meta(gt=0, le=60)] = 5.0
    limits: URLimits = URLimits()
    #: TCP offset from the flange [x, y, z, rx, ry, rz] (m, rad): the fingertip centre. The
    #: cell's one fingertip offset (``sdi calibrate tcp`` writes its translation); the
    #: scenarios do not carry one.
    tcp: tuple[float, float, float, float, float, float] = NOMINAL_TCP
    payload_kg: Annotated[float, msgspec.Meta(ge=0, le=16.0)] = 1.2
    #: Payload centre of gravity in the flange frame (m).
    payload_cog_m: tuple[float, float, float] = (0.0, 0.0, 0.08)
    #: Deceleration of ``stop()`` and of a tripped guarded move (stopl), m/s².
    stop_accel_m_s2: Annotated[float, msgspec.Meta(gt=0, le=15.0)] = 3.0
    #: Deceleration the control program uses when its heartbeat watchdog trips (stopj), rad/s².
    watchdog_decel_rad_s2: Annotated[float, msgspec.Meta(gt=0, le=40.0)] = 3.0
    #: The controller refuses ``unlock protective stop`` until this long after the stop.
    unlock_delay_s: Annotated[float, msgspec.Meta(ge=0, le=60)] = 5.0
    #: servoj look-ahead time (s) and gain used by ``servo_path``.
    servo_lookahead_s: Annotated[float, msgspec.Meta(ge=0.03, le=0.2)] = 0.1
    servo_gain: Annotated[float, msgspec.Meta(ge=100, le=2000)] = 300.0
