"""The cell configuration: where each device is, plus the scenario to run.

The same file shape serves the simulated cell (``sdi sim`` prints one) and real hardware.
"""

from __future__ import annotations

from pathlib import Path

import msgspec

from sdi_hw.config.camera import CameraConfig
from sdi_hw.config.load import decode_toml
from sdi_hw.config.robotiq import FT300Config, GripperLinkConfig
from sdi_hw.config.ur import URConfig


class CellConfig(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """Every device of the cell and the run-record folder."""

    ur: URConfig = URConfig()
    gripper: GripperLinkConfig = GripperLinkConfig()
    ft300: FT300Config = FT300Config()
    camera: CameraConfig = CameraConfig()
    scenario: str = "card"
    records_dir: str = "runs"


def load_cell_config(path: str | Path) -> CellConfig:
    """Load and validate a cell configuration file."""
    return decode_toml(Path(path), CellConfig)
