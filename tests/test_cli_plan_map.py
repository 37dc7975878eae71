"""`sdi plan` and `sdi map` from the command line: JSON shape, files, refusals."""

from __future__ import annotations

import json

import pytest

from sdi_hw.cli.main import main
from sdi_hw.config import scenario_names

PLAN_KEYS = {
    "gamma",
    "delta0_mm",
    "theta_l_deg",
    "theta_u_deg",
    "theta0_deg",
    "feasible",
    "reason",
    "path",
}
WAYPOINT_KEYS = {"primitive", "theta_deg", "psi_deg", "opening_mm", "force_closure", "equilibrium"}


@pytest.mark.parametrize("name", scenario_names())
def test_plan_json_for_every_preset(name, tmp_path, capsys) -> None:
    assert main(["plan", "--scenario", name, "--json", "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert PLAN_KEYS <= set(out) and out["feasible"] is True
    assert WAYPOINT_KEYS <= set(out["path"][0])
    assert (tmp_path / f"plan-{name}.png").stat().st_size > 10_000


def test_plan_overrides_and_auto(tmp_path, capsys) -> None:
    args = ["plan", "--length", "120", "--thickness", "2", "--delta0", "auto", "--theta0", "auto"]
    assert main([*args, "--mu-ab", "0.3", "--rho", "25", "--json", "--no-png"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["length_mm"] == 120 and out["feasible"]
    assert out["theta_l_deg"] < out["theta0_deg"] < out["theta_u_deg"]


def test_plan_refuses_infeasible_with_a_reason(capsys) -> None:
    assert main(["plan", "--delta0", "80", "--mu-ab", "0.05", "--no-png"]) == 3
    captured = capsys.readouterr()
    assert "infeasible: θ_u = " in captured.err and "feasible: no" in captured.out


def test_plan_refuses_a_bad_value_naming_it(capsys) -> None:
    assert main(["plan", "--thickness", "-1", "--no-png"]) == 1
    assert "key 'part.thickness_mm' = -1.0" in capsys.readouterr().err


def test_map_writes_png_and_json(tmp_path, capsys) -> None:
    assert (
        main(["map", "--out", str(tmp_path), "--gammas", "0.2,0.4", "--resolution", "2", "--json"])
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["theta_u_deg"]["0.4"] == pytest.approx(39.0, abs=0.5)
    data = json.loads((tmp_path / "map.json").read_text())
    assert len(data["theta_max_deg"]["0.2"]) == len(data["psi_deg"]) == 46
    assert (tmp_path / "map.png").stat().st_size > 10_000


@pytest.mark.parametrize("name", scenario_names())
def test_map_for_every_preset(name, tmp_path, capsys) -> None:
    assert (
        main(["map", "--scenario", name, "--out", str(tmp_path), "--resolution", "5", "--json"])
        == 0
    )
    assert json.loads(capsys.readouterr().out)["gammas"]


def test_map_refuses_bad_inputs(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit):
        main(["map", "--gammas", "0.2,1.5"])
    assert "every γ must lie in (0, 1)" in capsys.readouterr().err
    assert main(["map", "--mu-ab", "-0.1", "--out", str(tmp_path)]) == 1
    assert "--mu-ab = -0.1: must be in [0, 2.0]" in capsys.readouterr().err
