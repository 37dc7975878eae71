"""The executive's one path to its view poses: the cell file's ``[poses]`` (taught on a real
cell; written by the simulated cell for itself), as flange poses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sdi_hw.config.cell import load_cell_config
from sdi_hw.config.commissioning import TaughtPose, flange_views
from sdi_hw.fakes.cell import SimCell
from sdi_hw.geometry import matrix_to_pose, pose_to_matrix


def test_flange_views_take_the_taught_tcp_offset_out() -> None:
    offset = (0.001, -0.002, 0.21, 0.0, 0.0, 0.1)
    flange = (0.4, 0.1, 0.5, 3.1, 0.1, 0.0)
    tcp = matrix_to_pose(pose_to_matrix(flange) @ pose_to_matrix(offset))
    poses = {
        "view_part": TaughtPose(tcp_pose=tuple(tcp), tcp_offset=offset),  # type: ignore[arg-type]
        "home": TaughtPose(tcp_pose=flange),
    }
    views = flange_views(poses)
    assert set(views) == {"part"}  # no view_hole: the camera looks from where the arm is
    assert np.allclose(views["part"], flange, atol=1e-9)


@pytest.mark.timeout(120)
async def test_the_simulated_cell_writes_its_views_as_poses(tmp_path: Path) -> None:
    async with SimCell("card") as cell:
        path = tmp_path / "cell.toml"
        path.write_text(cell.cell_config_toml())
        cfg = load_cell_config(path)
        views = flange_views(cfg.poses)
        expected = cell.view_poses()
    assert set(views) == {"part", "hole"}
    for body, flange in expected.items():
        # The part settles in its holder under gravity between the two readings (~20 µm).
        assert np.allclose(pose_to_matrix(views[body]), flange, atol=1e-4), body
    assert cfg.poses["view_part"].joints is None
