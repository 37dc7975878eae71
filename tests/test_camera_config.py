"""The [camera] table of the cell config: defaults, new keys, and refusals naming the key."""

from __future__ import annotations

import pytest

from sdi_hw.config import CellConfig, decode_toml
from sdi_hw.errors import ConfigError


def test_camera_table_decodes_with_new_keys() -> None:
    cfg = decode_toml(
        """
[camera]
source = "http://127.0.0.1:8080/stream.mjpg"
fps = 30
exposure = 156
focus = 0
decimation = 1.5
quad_sigma = 0.6
average_frames = 12
min_sightings = 5
[camera.part_tag]
tag_id = 7
size_m = 0.025
body_in_tag = [0.0, 0.0, -0.04, 0.0, 0.0, 0.0]
""",
        CellConfig,
    ).camera
    assert cfg.source.startswith("http://") and cfg.fps == 30.0
    assert cfg.exposure == 156 and cfg.focus == 0 and not cfg.autofocus
    assert (cfg.decimation, cfg.quad_sigma, cfg.average_frames) == (1.5, 0.6, 12)
    assert cfg.part_tag.tag_id == 7 and cfg.hole_tag.tag_id == 2  # untouched default


@pytest.mark.parametrize(
    ("table", "needle"),
    [
        ("decimation = 0.5", "key 'camera.decimation' = 0.5"),
        ("family = 'tag99h1'", "key 'camera.family' = 'tag99h1'"),
        ("max_hamming = 4", "key 'camera.max_hamming' = 4"),
        ("stall_timeout_s = 0", "key 'camera.stall_timeout_s' = 0"),
        ("expose = 3", "unknown key 'camera.expose'"),
        ("intrinsics = { dist = [0.1, 0.0] }", "key 'camera.intrinsics.dist'"),
    ],
)
def test_bad_camera_values_name_the_key(table: str, needle: str) -> None:
    with pytest.raises(ConfigError) as info:
        decode_toml(f"[camera]\n{table}\n", CellConfig)
    assert needle in str(info.value)
