"""Typed, validated configuration (TOML in, frozen msgspec structs out).

Units are in the key names (``_mm``, ``_deg``, ``_n``, ``_kg``, ``_s``); code converts to SI
at the point of use.
"""

from sdi_hw.config.cell import CellConfig, load_cell_config
from sdi_hw.config.load import decode_toml
from sdi_hw.config.task import (
    Friction,
    Gripper,
    Hole,
    Part,
    PlanParams,
    Scenario,
    Speeds,
    Thresholds,
    Variants,
    load_scenario,
    preset_names,
    scenario_names,
    variant_names,
)

__all__ = [
    "CellConfig",
    "Friction",
    "Gripper",
    "Hole",
    "Part",
    "PlanParams",
    "Scenario",
    "Speeds",
    "Thresholds",
    "Variants",
    "decode_toml",
    "load_cell_config",
    "load_scenario",
    "preset_names",
    "scenario_names",
    "variant_names",
]
