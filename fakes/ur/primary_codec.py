"""Primary/secondary interface messages (spec §3.2): framing, robot messages, robot state."""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np

from sdi_hw.fakes.ur.modes import JointMode

ROBOT_STATE = 16
ROBOT_MESSAGE = 20

# robot message types
TEXT = 0
VERSION = 3
SAFETY_MODE = 5
ERROR_CODE = 6
KEY = 7
RUNTIME_EXCEPTION = 10

#: Robot message source used for everything this fake reports (the controller).
SOURCE_CONTROLLER = -2

#: Six joint values or a pose: a list, or the controller's numpy arrays.
Floats = Sequence[float] | np.ndarray

# ERROR_CODE report levels
INFO_LEVEL, WARNING_LEVEL, VIOLATION_LEVEL, FAULT_LEVEL = 1, 2, 3, 4


def frame(message_type: int, body: bytes) -> bytes:
    return struct.pack(">iB", 5 + len(body), message_type) + body


def robot_message(timestamp_us: int, rmtype: int, payload: bytes) -> bytes:
    head = struct.pack(">QbB", timestamp_us, SOURCE_CONTROLLER, rmtype)
    return frame(ROBOT_MESSAGE, head + payload)


def version_message(ts: int, version: Sequence[int], build_date: str) -> bytes:
    name = b"URControl"
    major, minor, bugfix, build = version
    payload = (
        struct.pack(">b", len(name)) + name + struct.pack(">BBii", major, minor, bugfix, build)
    )
    return robot_message(ts, VERSION, payload + build_date.encode())


def text_message(ts: int, text: str) -> bytes:
    return robot_message(ts, TEXT, text.encode("utf-8"))


def key_message(ts: int, code: int, argument: int, title: str, text: str) -> bytes:
    t = title.encode()
    payload = struct.pack(">iiB", code, argument, len(t)) + t + text.encode()
    return robot_message(ts, KEY, payload)


def runtime_exception(ts: int, line: int, column: int, text: str) -> bytes:
    return robot_message(ts, RUNTIME_EXCEPTION, struct.pack(">II", line, column) + text.encode())


def error_code(ts: int, code: int, argument: int, level: int, text: str) -> bytes:
    # data_type is one byte (URCL error_code_message.h), not the spec's uint32.
    payload = struct.pack(">iiiBI", code, argument, level, 0, 0) + text.encode()
    return robot_message(ts, ERROR_CODE, payload)


def safety_mode_message(ts: int, code: int, argument: int, mode: int) -> bytes:
    return robot_message(ts, SAFETY_MODE, struct.pack(">iiBI", code, argument, mode, 0) + b"\0" * 4)


def _sub(sub_type: int, body: bytes) -> bytes:
    return struct.pack(">IB", 5 + len(body), sub_type) + body


def robot_state(
    ts_us: int,
    *,
    power_on: bool,
    estopped: bool,
    pstopped: bool,
    running: bool,
    paused: bool,
    robot_mode: int,
    speed_fraction: float,
    q: Floats,
    qd: Floats,
    tcp_pose: Floats,
    tcp_offset: Floats,
) -> bytes:
    """ROBOT_STATE with ROBOT_MODE_DATA (5.x layout), JOINT_DATA and CARTESIAN_INFO."""
    mode = struct.pack(
        ">Q???????bBdddB",
        ts_us,
        True,
        True,
        power_on,
        estopped,
        pstopped,
        running,
        paused,
        robot_mode,
        0,
        speed_fraction,
        speed_fraction,
        1.0,
        0,
    )
    joint_mode = JointMode.RUNNING  # JOINT_DATA always reports running joints
    joints = b"".join(
        struct.pack(">dddffffB", q[i], q[i], qd[i], 0.0, 48.0, 30.0, 35.0, joint_mode)
        for i in range(6)
    )
    cart = struct.pack(">12d", *tcp_pose, *tcp_offset)
    return frame(ROBOT_STATE, _sub(0, mode) + _sub(1, joints) + _sub(4, cart))
