"""``sdi calibrate tcp`` and then ``sdi calibrate gripper`` on ``sdi sim --perturb``: the CLI
as a script runs them (``--yes --json --write``), each result is held to issue 15's figures
against the hidden truth (TCP within 0.3 mm, stroke line within 0.2 mm over the whole
stroke), the cell file keeps its comments and gains the values and the ids, and the gripper
driver then maps counts to openings by the calibrated line; a run started from where the
touch-offs leave the arm (over the table, away from `[poses].home`) is refused before anything
moves."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from calibration_cli import calibrate_cli, sdi_cli
from doubles.operator import jog_to_table

from sdi_hw.config.cell import load_cell_config
from sdi_hw.drivers.robotiq.gripper_codec import StrokeMap
from sdi_hw.fakes.cell_process import SimChild

SEED = 3
CLI_TIMEOUT_S = 420.0


async def _cli(*args: str) -> tuple[int, dict[str, Any] | None, str]:
    return await calibrate_cli(*args, timeout_s=CLI_TIMEOUT_S)


def _json(path: Path) -> dict[str, Any]:
    return dict(json.loads(path.read_text()))


def _size(path: Path) -> int:
    return path.stat().st_size


@pytest.mark.timeout(1000)
async def test_tcp_then_gripper_on_a_perturbed_cell_meet_the_figures(tmp_path: Path) -> None:
    truth_path = tmp_path / "truth.json"
    extra = ["--perturb", str(SEED), "--truth-out", str(truth_path)]
    async with SimChild("card", workdir=tmp_path, extra_args=extra) as sim:
        cfg_path = sim.config_path
        await jog_to_table(cfg_path)
        # Without a calibrated TCP the gripper's procedure refuses, before anything moves.
        code, _, err = await _cli("gripper", "--config", str(cfg_path), "--yes")
        assert code == 1 and "calibrate tcp --write` first" in err
        code, result, err = await _cli(
            "tcp", "--config", str(cfg_path), "--yes", "--json", "--write"
        )
        assert code == 0, err[-3000:]
        assert "will touch the table with the fingertips" in err
        truth = _json(truth_path)
        assert result is not None and result["written"]
        err_tcp = np.linalg.norm(np.subtract(result["tcp_m"], truth["tcp_m"]))
        assert err_tcp <= 0.0003, (result["tcp_m"], truth["tcp_m"])
        record = _json(Path(result["record"]))
        assert record["id"] == result["id"] and len(record["touches"]) == 6
        assert _size(Path(result["png"])) > 0
        cfg = load_cell_config(cfg_path)
        assert cfg.calibration.tcp == result["id"]
        assert cfg.ur.tcp[:3] == pytest.approx(result["tcp_m"], abs=1e-8)
        assert cfg_path.read_text().startswith("# Written by `sdi sim`")

        # Three openings (the default is four): the fewest the line checks itself with, and
        # two touches fewer in CI; bench/calibration.py --procedure touch runs the default.
        code, result, err = await _cli(
            "gripper", "--config", str(cfg_path), "--yes", "--json", "--write",
            "--widths", "80", "30", "8",
        )  # fmt: skip
        assert code == 0, err[-3000:]
        assert result is not None and result["written"]
        got, true = result["gripper"], truth["gripper"]
        spec = cfg.gripper.model_spec
        counts = np.arange(spec.open_count, spec.closed_count + 1)
        off = np.abs(
            (got["open_mm"] - got["mm_per_count"] * counts)
            - (true["open_mm"] - true["mm_per_count"] * counts)
        )
        assert off.max() <= 0.2, (got, true)
        cfg = load_cell_config(cfg_path)
        assert cfg.calibration.gripper == result["id"]
        # The driver's width <-> count now follows the calibrated line.
        stroke = StrokeMap.for_model(spec, cfg.gripper.stroke_calibration)
        for c in (10, 120, 220):
            assert stroke.to_mm(c) == pytest.approx(
                true["open_mm"] - true["mm_per_count"] * c, abs=0.2
            )

        # The touch-offs left the fingertips over the table: a run from there is refused
        # before anything moves (its first move would sweep the holder), naming home.
        code, _, run_err = await sdi_cli(
            "run", "--config", str(cfg_path), "--out", str(tmp_path / "runs"),
            timeout_s=CLI_TIMEOUT_S,
        )  # fmt: skip
        assert code == 1, run_err[-2000:]
        assert "from [poses].home" in run_err and "jog it home" in run_err
        assert not (tmp_path / "runs").exists()
