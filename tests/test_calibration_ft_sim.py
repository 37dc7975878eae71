"""``sdi calibrate ft`` on ``sdi sim --perturb``: the CLI as a script runs it (``--yes
--json --write``), the result is held to issue 15's figures against the hidden truth, the
cell file keeps its comments and gains the values and the id, and with them the driver reads
a tilted tool as zero at rest without a tare."""

from __future__ import annotations

import contextlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
from calibration_cli import calibrate_cli, record_and_png

from sdi_hw.calibration import motion
from sdi_hw.calibration.ft import FTOptions, plan_orientations
from sdi_hw.config.cell import load_cell_config
from sdi_hw.drivers.robotiq.ft300 import FT300
from sdi_hw.drivers.robotiq.ft300_payload import sensor_orientation_from_tcp
from sdi_hw.drivers.ur.arm import Arm
from sdi_hw.executive.cell import connect_arm, connect_ft
from sdi_hw.fakes.cell_process import SimChild

SEED = 3
#: The CLI's whole run: six orientations, 50 readings each (about 40 s on an idle machine).
CLI_TIMEOUT_S = 150.0


async def _mean_at_rest(ft: FT300, arm: Arm, n: int = 100) -> np.ndarray:
    """The mean of the last half of ``n`` samples once the arm reports rest."""
    await arm.rtde.wait_for(
        lambda s: max(abs(v) for v in s.values["actual_TCP_speed"]) < 1e-3, 10.0
    )
    with ft.subscribe(depth=n + 16) as sub:
        values = [(await sub.get()).wrench for _ in range(n)]
    return np.mean(values[n // 2 :], axis=0)


@pytest.mark.timeout(240)
async def test_calibrate_ft_on_a_perturbed_cell_meets_the_figures(tmp_path: Path) -> None:
    truth_path = tmp_path / "truth.json"
    extra = ["--perturb", str(SEED), "--truth-out", str(truth_path)]
    async with SimChild("card", workdir=tmp_path, extra_args=extra) as sim:
        cfg_path = sim.config_path
        code, result, err = await calibrate_cli(
            *("ft", "--config", str(cfg_path), "--yes", "--json", "--write"),
            *("--poses", "6", "--samples", "50"),
            timeout_s=CLI_TIMEOUT_S,
        )
        assert code == 0 and result is not None, err[-2000:]
        assert "will turn the tool through 6 orientations" in err
        truth = json.loads(truth_path.read_text())["ft300"]
        got = result["ft300"]
        db = np.subtract(got["bias"], truth["bias"])
        assert np.abs(db[:3]).max() <= 0.3, (got, truth)
        assert np.abs(db[3:]).max() <= 0.01, (got, truth)
        assert abs(got["payload_kg"] / truth["payload_kg"] - 1) <= 0.03
        assert np.linalg.norm(np.subtract(got["cog_m"], truth["cog_m"])) <= 0.003
        assert result["written"]
        record, png_bytes = record_and_png(result)
        assert record["id"] == result["id"] and len(record["poses"]) == 6 and png_bytes > 0
        # The file: comments kept, the values and the id written.
        text = cfg_path.read_text()
        assert text.startswith("# Written by `sdi sim`")
        cfg = load_cell_config(cfg_path)
        assert cfg.calibration.ft == result["id"]
        assert cfg.ft300.payload_kg == pytest.approx(got["payload_kg"], rel=1e-6)
        assert cfg.ur.payload_kg == pytest.approx(got["payload_kg"] + 0.3, rel=1e-6)
        # With the calibrated file, a tilted tool reads ~0 at rest: no tare.
        async with contextlib.AsyncExitStack() as stack:
            arm = await connect_arm(cfg.ur, stack)
            ft = await connect_ft(cfg.ft300, stack)
            ft.follow_orientation(sensor_orientation_from_tcp(arm.tcp_pose, cfg.ur.tcp))
            start = [float(v) for v in arm.tcp_pose()]
            tilted = plan_orientations(start, FTOptions(poses=6, tilt_deg=35.0))[2]
            await motion.move_to(arm, tilted, 0.25, 0.5)
            w = await _mean_at_rest(ft, arm)
            assert np.abs(w[:3]).max() < 0.3, w
            assert np.abs(w[3:]).max() < 0.01, w
            ft.follow_orientation(None)  # the payload's weight, as a tare-less reading shows
            weight = await _mean_at_rest(ft, arm, 20)
            assert np.linalg.norm(weight[:3]) == pytest.approx(
                got["payload_kg"] * 9.80665, rel=0.03
            )
            assert math.isfinite(weight[2])
            await motion.move_to(arm, start, 0.25, 0.5)
