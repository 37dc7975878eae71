"""``sdi map``: the grasp map (force-closure regions over θ-ψ for each γ), as PNG and JSON."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from sdi_hw.config import load_scenario
from sdi_hw.errors import ConfigError
from sdi_hw.mechanics.contacts import ContactModel
from sdi_hw.mechanics.grasp_map import PAPER_GAMMAS, theta_max
from sdi_hw.output import emit_json, progress


def _gammas(text: str) -> list[float]:
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected numbers separated by commas: {text!r}"
        ) from None
    if not values or any(not 0 < v < 1 for v in values):
        raise argparse.ArgumentTypeError(f"every γ must lie in (0, 1): {text!r}")
    return values


def add_arguments(p: argparse.ArgumentParser, name: str = "map") -> None:
    p.add_argument("--scenario", help="take friction and thickness from this preset")
    p.add_argument(
        "--mu-ab", type=float, default=None, metavar="MU", help="friction at A and B (0.2)"
    )
    p.add_argument("--mu-g", type=float, default=None, metavar="MU", help="friction at G (0)")
    p.add_argument("--thickness-ratio", type=float, default=None, metavar="T/L", help="t/ℓ (0)")
    p.add_argument(
        "--gammas", type=_gammas, default=list(PAPER_GAMMAS), metavar="G1,G2,…", help="γ list"
    )
    p.add_argument("--resolution", type=float, default=1.0, metavar="DEG", help="ψ step (1°)")
    p.add_argument("--out", type=Path, default=Path("out"), help="folder for map.png/map.json")
    p.add_argument("--json", action="store_true", help="print the map summary as one JSON object")


def run(args: argparse.Namespace) -> int:
    if not 0 < args.resolution <= 10:
        raise ConfigError(f"--resolution = {args.resolution}: must be in (0, 10] degrees")
    mu_ab, mu_g, tau = 0.2, 0.0, 0.0
    title = "grasp map"
    if args.scenario:
        s = load_scenario(args.scenario)
        mu_ab, mu_g = s.friction.mu_a, s.friction.mu_g
        tau = s.part.thickness_mm / s.part.length_mm
        title = f"grasp map, {s.name}"
    mu_ab = mu_ab if args.mu_ab is None else args.mu_ab
    mu_g = mu_g if args.mu_g is None else args.mu_g
    tau = tau if args.thickness_ratio is None else args.thickness_ratio
    for key, value, hi in (
        ("--mu-ab", mu_ab, 2.0),
        ("--mu-g", mu_g, 2.0),
        ("--thickness-ratio", tau, 0.5),
    ):
        if not 0 <= value <= hi:
            raise ConfigError(f"{key} = {value}: must be in [0, {hi}]")
    model = ContactModel(mu_ab, mu_ab, mu_g, tau)
    psis = np.arange(0.0, 90.0 + 1e-9, args.resolution)
    boundary = np.stack([theta_max(g, psis, model) for g in args.gammas])
    result = {
        "mu_ab": mu_ab,
        "mu_g": mu_g,
        "thickness_ratio": tau,
        "resolution_deg": args.resolution,
        "psi_deg": psis.round(6).tolist(),
        "gammas": args.gammas,
        "theta_max_deg": {
            f"{g:g}": b.round(3).tolist() for g, b in zip(args.gammas, boundary, strict=True)
        },
        "theta_u_deg": {
            f"{g:g}": round(float(b.min()), 3) for g, b in zip(args.gammas, boundary, strict=True)
        },
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "map.json").write_text(json.dumps(result))
    from sdi_hw.plots import save_map_png

    save_map_png(
        args.out / "map.png",
        np.array(args.gammas),
        psis,
        boundary,
        f"{title} (μ_AB = {mu_ab:g}, μ_G = {mu_g:g})",
    )
    progress(f"wrote {args.out / 'map.png'} and {args.out / 'map.json'}")
    if args.json:
        emit_json(
            {k: result[k] for k in ("mu_ab", "mu_g", "thickness_ratio", "gammas", "theta_u_deg")}
            | {"png": str(args.out / "map.png"), "json": str(args.out / "map.json")}
        )
    else:
        for g in args.gammas:
            print(f"γ = {g:g}: θ_u = {result['theta_u_deg'][f'{g:g}']:.2f}°")
    return 0
