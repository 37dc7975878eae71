"""Serial settings for the Robotiq 2F gripper and the FT 300 sensor."""

from __future__ import annotations

from typing import Annotated, Literal

import msgspec

DeviceId = Annotated[int, msgspec.Meta(ge=1, le=247)]
Baud = Literal[9600, 19200, 38400, 57600, 115200]


class GripperLinkConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """The 2F gripper's RS-485 link (Modbus RTU, 115200 8N1, device id 9 by default)."""

    port: str = "/dev/robotiq_2f"
    device_id: DeviceId = 9
    baudrate: Baud = 115200
    timeout_s: Annotated[float, msgspec.Meta(gt=0, le=5)] = 0.2
    retries: Annotated[int, msgspec.Meta(ge=0, le=10)] = 2
    activation_timeout_s: Annotated[float, msgspec.Meta(gt=0, le=30)] = 8.0
    move_timeout_s: Annotated[float, msgspec.Meta(gt=0, le=30)] = 5.0
    poll_hz: Annotated[float, msgspec.Meta(gt=0, le=250)] = 100.0
    #: Stroke calibration: pairs (position count, opening mm); empty means the nominal mapping.
    stroke_calibration: list[tuple[int, float]] = []


class FT300Config(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """The FT 300's serial link (19200 8N1, device id 9) and its stream watchdog."""

    port: str = "/dev/robotiq_ft300"
    device_id: DeviceId = 9
    baudrate: Baud = 19200
    stale_after_s: Annotated[float, msgspec.Meta(gt=0, le=1)] = 0.03
    tare_samples: Annotated[int, msgspec.Meta(ge=1, le=1000)] = 50
