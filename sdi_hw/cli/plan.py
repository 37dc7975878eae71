"""``sdi plan``: print the plan of a scenario and draw its path over the grasp map."""

from __future__ import annotations

import argparse
from pathlib import Path

from sdi_hw.cli.scenario_args import add_scenario_arguments, scenario_from_args
from sdi_hw.mechanics.bounds import PSI_SAMPLES_DEG
from sdi_hw.mechanics.contacts import ContactModel
from sdi_hw.mechanics.grasp_map import theta_max
from sdi_hw.output import emit_json, progress
from sdi_hw.planner import Plan, plan

#: Exit status when the inputs admit no safe plan (the reason is printed).
EXIT_INFEASIBLE = 3


def add_arguments(p: argparse.ArgumentParser, name: str = "plan") -> None:
    add_scenario_arguments(p)
    p.add_argument("--resolution", type=float, default=1.0, metavar="DEG", help="path step")
    p.add_argument("--out", type=Path, default=Path("out"), help="folder for the PNG")
    p.add_argument("--no-png", action="store_true", help="do not draw the PNG")
    p.add_argument("--json", action="store_true", help="print the plan as one JSON object")


def format_plan(p: Plan) -> str:
    """The human-readable plan."""
    lines = [
        f"scenario {p.scenario}: part {p.length_mm:g} × {p.thickness_mm:g} mm",
        f"  δ0 = {p.delta0_mm:g} mm   γ = {p.gamma:.3f}   largest ψ = {p.psi_max_deg:.1f}°",
        f"  θ_ℓ = {p.theta_l_deg:.2f}°   θ_u = {p.theta_u_deg:.2f}°   θ0 = {p.theta0_deg:.2f}°",
        f"  ε1 = {p.eps1_deg:g}°   ε2 = {p.eps2_deg:g}°",
        f"  feasible: {'yes' if p.feasible else 'no'} — {p.reason}",
    ]
    if p.path:
        lines.append("  path (primitive: θ, ψ, opening; FC = force closure, EQ = equilibrium):")
        shown = [w for k, w in enumerate(p.path) if k % 10 == 0 or k == len(p.path) - 1]
        for w in shown:
            marks = ("FC" if w.force_closure else "--") + " " + ("EQ" if w.equilibrium else "--")
            lines.append(
                f"    {w.primitive:8s} θ {w.theta_deg:6.2f}°  ψ {w.psi_deg:6.2f}°  "
                f"d {w.opening_mm:6.2f} mm  {marks}"
            )
        lines.append(f"  ({len(p.path)} waypoints; --json lists them all)")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    if args.resolution <= 0 or args.resolution > 10:
        raise SystemExit("sdi plan: error: --resolution must be in (0, 10] degrees")
    scenario = scenario_from_args(args)
    result = plan(scenario, resolution_deg=args.resolution)
    if not args.no_png:
        from sdi_hw.plots import save_plan_png

        f = scenario.friction
        model = ContactModel(
            f.mu_a, f.mu_b, f.mu_g, scenario.part.thickness_mm / scenario.part.length_mm
        )
        boundary = theta_max(result.gamma, PSI_SAMPLES_DEG, model)
        args.out.mkdir(parents=True, exist_ok=True)
        png = args.out / f"plan-{scenario.name}.png"
        save_plan_png(png, result, PSI_SAMPLES_DEG, boundary, result.gamma)
        progress(f"wrote {png}")
    if args.json:
        emit_json(result.to_dict())
    else:
        print(format_plan(result))
    if not result.feasible:
        progress(f"sdi plan: infeasible: {result.reason}")
        return EXIT_INFEASIBLE
    return 0
