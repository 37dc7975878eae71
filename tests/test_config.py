"""Configuration: presets load, bad values are refused with the key, the value and the rule."""

from __future__ import annotations

import pytest

from sdi_hw.config import CellConfig, decode_toml, load_scenario, scenario_names
from sdi_hw.errors import ConfigError

TABLE_I = {
    # name: (length, thickness, delta0, theta0, eps1, eps2)
    "card": (85, 5, 40, 30, 20, 10),
    "frame": (177, 3, 55, 30, 15, 7),
    "battery": (65, 5, 21, 40, 23, 10),
    "lego": (48, 3, 15, 45, 52, 20),
    "lid": (385, 12, 36, 15, 30, 3),
    "drycell": (49, 14, 20, 45, 50, 30),
    "vertical": (85, 5, 10, 45, 45, 11),
    "expedited": (85, 5, 20, 30, 20, 5),
}


def test_all_eight_table_i_rows_are_presets() -> None:
    assert scenario_names() == list(TABLE_I)


@pytest.mark.parametrize("name", list(TABLE_I))
def test_preset_matches_table_i(name: str) -> None:
    s = load_scenario(name)
    length, thick, d0, t0, e1, e2 = TABLE_I[name]
    assert (s.part.length_mm, s.part.thickness_mm) == (length, thick)
    assert (s.plan.delta0_mm, s.plan.theta0_deg) == (d0, t0)
    assert (s.plan.eps1_deg, s.plan.eps2_deg) == (e1, e2)


def test_vertical_preset_is_a_vertical_hole() -> None:
    assert load_scenario("vertical").hole.orientation == "vertical"
    assert load_scenario("card").hole.orientation == "level"


@pytest.mark.parametrize(
    ("overrides", "needle"),
    [
        (
            {"gripper": {"max_opening_mm": -3}},
            "key 'gripper.max_opening_mm' = -3: Expected `float` > 0",
        ),
        ({"part": {"lenght_mm": 3}}, "unknown key 'part.lenght_mm'"),
        ({"part": {"thickness_mm": 90}}, "key 'part.thickness_mm' = 90.0: must be below"),
        ({"hole": {"orientation": "sideways"}}, "key 'hole.orientation' = 'sideways'"),
        ({"friction": {"mu_a": 5}}, "key 'friction.mu_a' = 5"),
        ({"plan": {"delta0_mm": 100}}, "key 'plan.delta0_mm' = 100"),
    ],
)
def test_bad_values_name_key_value_and_rule(overrides: dict, needle: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_scenario("card", overrides)
    assert needle in str(info.value)


def test_unknown_scenario_lists_the_choices() -> None:
    with pytest.raises(ConfigError, match="unknown scenario 'nope': choose one of card"):
        load_scenario("nope")


def test_cell_config_from_toml() -> None:
    cfg = decode_toml('[ur]\nhost = "10.0.0.2"\n[gripper]\nport = "/dev/ttyUSB0"\n', CellConfig)
    assert cfg.ur.host == "10.0.0.2" and cfg.gripper.port == "/dev/ttyUSB0"
    assert cfg.gripper.device_id == 9 and cfg.ft300.baudrate == 19200


def test_cell_config_bad_device_id() -> None:
    with pytest.raises(ConfigError, match=r"key 'gripper.device_id' = 300: Expected `int` <= 247"):
        decode_toml("[gripper]\ndevice_id = 300\n", CellConfig)


def test_cell_config_bad_toml() -> None:
    with pytest.raises(ConfigError, match="not valid TOML"):
        decode_toml("[ur\nhost=1\n", CellConfig)


# --- the cell file's [executive] table ---------------------------------------------------------


def test_the_executive_table_names_every_tunable() -> None:
    # The schema (core) and the options (executive) are written apart; they must agree.
    from dataclasses import fields

    from sdi_hw.config.executive import ExecutiveTable, ProfileTable
    from sdi_hw.executive.options import CellOptions, Profile

    assert set(ExecutiveTable.__struct_fields__) == {f.name for f in fields(CellOptions)}
    assert set(ProfileTable.__struct_fields__) == {f.name for f in fields(Profile)}


def test_an_executive_override_takes_effect() -> None:
    from sdi_hw.executive.options import EXPEDITED, CellOptions, run_options

    cfg = decode_toml(
        "[executive]\nretreat_mm = 30\nvision_max_age_s = 4.5\nsearch_fast_mm_s = 20.0\n"
        "sensor_in_tool_rotvec = [0.0, 0.0, 1.5]\n"
        "[executive.expedited]\nrelease_mm_s = 120.0\n",
        CellConfig,
    )
    opt = run_options(cfg.executive)
    assert opt.retreat_mm == 30.0 and opt.vision_max_age_s == 4.5
    assert opt.sensor_in_tool_rotvec == (0.0, 0.0, 1.5)
    assert opt.expedited.release_mm_s == 120.0
    # What the table leaves out keeps the defaults and the presets of `sdi run`.
    assert opt.expedited.clearance_mm == EXPEDITED.clearance_mm
    assert opt.vision_timeout_s == 20.0 and opt.relieve_max_mm == 2.0
    assert opt.edge_clearance_mm == CellOptions().edge_clearance_mm
    # The profile a scenario follows comes from the options, chosen by variants.expedited.
    assert opt.profile(load_scenario("expedited")).release_mm_s == 120.0
    card = opt.profile(load_scenario("card"))
    assert card.release_mm_s == opt.grip_speed_mm_s and card.search_fast_mm_s == 20.0
    assert card.search_margin_mm == CellOptions().search_margin_mm


def test_sdi_run_options_without_a_table_are_the_presets() -> None:
    from dataclasses import replace

    from sdi_hw.executive.options import CellOptions, run_options

    assert run_options() == run_options(CellConfig().executive)
    assert run_options() == replace(
        CellOptions(),
        vision_max_age_s=6.0,
        vision_timeout_s=20.0,
        grasp_settle_s=0.3,
        relieve_max_mm=2.0,
        relieve_mm_s=2.0,
        regrasp_continuous=True,
    )
    # The expedited profile keeps its chunks; the normal one streams.
    from sdi_hw.config import load_scenario

    assert run_options().profile(load_scenario("card")).regrasp_continuous
    assert not run_options().profile(load_scenario("expedited")).regrasp_continuous


@pytest.mark.parametrize(
    ("table", "needle"),
    [
        ("[executive]\nretreat_m = 30\n", "unknown key 'executive.retreat_m'"),
        (
            "[executive.expedited]\nrelease_mms = 1\n",
            "unknown key 'executive.expedited.release_mms'",
        ),
        (
            "[executive]\nrelieve_mm_s = -2\n",
            "key 'executive.relieve_mm_s' = -2: Expected `float` > 0",
        ),
        ("[executive]\ngrasp_settle_s = 'long'\n", "key 'executive.grasp_settle_s' = 'long'"),
        (
            "[executive.expedited]\naccel_factor = 9\n",
            "key 'executive.expedited.accel_factor' = 9: Expected `float` <= 4",
        ),
    ],
)
def test_a_bad_executive_table_is_refused_naming_key_value_and_rule(
    table: str, needle: str
) -> None:
    with pytest.raises(ConfigError) as info:
        decode_toml(table, CellConfig)
    assert needle in str(info.value)
