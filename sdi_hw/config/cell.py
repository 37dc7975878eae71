"""The cell configuration: where each device is, the scenario to run, and the executive's
tunables for this cell (``[executive]``, ``sdi_hw.config.executive``).

The same file shape serves the simulated cell (``sdi sim`` prints one) and real hardware.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import msgspec

from sdi_hw.config.camera import CameraConfig
from sdi_hw.config.commissioning import CalibrationIds, TaughtPose
from sdi_hw.config.executive import ExecutiveTable
from sdi_hw.config.load import decode_toml
from sdi_hw.config.robotiq import FT300Config, GripperLinkConfig
from sdi_hw.config.ur import URConfig


class CellConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """Every device of the cell, the run-record folder, the service's log level, the
    executive's overrides, the calibrations in force and the taught poses."""

    ur: URConfig = URConfig()
    gripper: GripperLinkConfig = GripperLinkConfig()
    ft300: FT300Config = FT300Config()
    camera: CameraConfig = CameraConfig()
    scenario: str = "card"
    records_dir: str = "runs"
    #: ``sdi service``'s log level unless ``--log-level`` says otherwise.
    log_level: Literal["DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL"] | None = None
    executive: ExecutiveTable = ExecutiveTable()
    calibration: CalibrationIds = CalibrationIds()
    #: The simulated cell's control channel, ``"HOST:PORT"`` (``sdi sim`` writes it): the run
    #: relays its state changes there (``sdi_hw.executive.state_relay``). A real cell has none.
    sim_control: Annotated[str, msgspec.Meta(pattern=r"^[^:\s]+:[0-9]{1,5}$")] | None = None
    #: Poses taught with ``sdi teach NAME`` (``view_part``, ``view_hole``, ``home``, ...).
    poses: dict[str, TaughtPose] = {}


def load_cell_config(path: str | Path) -> CellConfig:
    """Load and validate a cell configuration file."""
    return decode_toml(Path(path), CellConfig)
