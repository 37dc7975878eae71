"""``sdi calibrate camera`` then ``sdi calibrate hand-eye`` on ``sdi sim --perturb``: the CLI
as a script runs them (``--yes --json --write``) from where an operator would leave the arm
(the camera over the board), each result is held to issue 15's figures against the hidden
truth, and the cell file keeps its comments and gains the values and the ids."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from calibration_cli import calibrate_cli, record_and_png
from doubles.operator import (
    CAMERA_GOALS,
    HAND_EYE_GOALS,
    camera_errors,
    hand_eye_errors,
    jog_over_board,
)

from sdi_hw.config.cell import load_cell_config
from sdi_hw.fakes.cell_process import SimChild

SEED = 2
#: Each CLI run's bound (about 40 s each on an idle machine).
CLI_TIMEOUT_S = 180.0


async def _calibrate(procedure: str, cfg_path: Path, *extra: str) -> tuple[dict[str, Any], str]:
    code, result, err = await calibrate_cli(
        *(procedure, "--config", str(cfg_path), "--yes", "--json", "--write", *extra),
        timeout_s=CLI_TIMEOUT_S,
    )
    assert code == 0 and result is not None, err[-2000:]
    return result, err


@pytest.mark.timeout(420)
async def test_camera_then_hand_eye_on_a_perturbed_cell_meet_the_figures(tmp_path: Path) -> None:
    truth_path = tmp_path / "truth.json"
    extra = ["--perturb", str(SEED), "--truth-out", str(truth_path)]
    async with SimChild("card", workdir=tmp_path, extra_args=extra) as sim:
        cfg_path = sim.config_path
        await jog_over_board(cfg_path, sim.endpoints["board_view"])
        truth = json.loads(truth_path.read_text())

        got, err = await _calibrate("camera", cfg_path, "--views", "15")
        assert "will move the camera through 15 views" in err
        cam = got["camera"]
        err = camera_errors(cam, truth["camera"])
        assert all(err[k] <= CAMERA_GOALS[k] for k in CAMERA_GOALS), (err, cam, truth["camera"])
        record, png_bytes = record_and_png(got)
        assert got["written"] and png_bytes > 0
        assert record["id"] == got["id"] and len(record["views"]) >= 15
        cfg = load_cell_config(cfg_path)
        assert cfg.calibration.camera == got["id"]
        assert cfg.camera.intrinsics.fx == pytest.approx(cam["fx"], rel=1e-6)

        got, err = await _calibrate("hand-eye", cfg_path, "--views", "10")
        err = hand_eye_errors(got["cam_in_flange"], truth["cam_in_flange"])
        assert all(err[k] <= HAND_EYE_GOALS[k] for k in HAND_EYE_GOALS), (err, got)
        assert set(got["methods"]) >= {"tsai", "park"}
        text = cfg_path.read_text()
        assert text.startswith("# Written by `sdi sim`")
        cfg = load_cell_config(cfg_path)
        assert cfg.calibration.hand_eye == got["id"] and cfg.calibration.camera is not None
        assert cfg.camera.cam_in_flange == pytest.approx(got["cam_in_flange"], abs=1e-8)
