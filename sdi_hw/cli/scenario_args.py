"""Command-line options shared by commands that take a scenario and overrides of it."""

from __future__ import annotations

import argparse
from typing import Any

from sdi_hw.config import Scenario, load_scenario
from sdi_hw.config.task import DEFAULT_SCENARIO


def _auto_or_float(text: str) -> float | str:
    if text == "auto":
        return "auto"
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or 'auto', got {text!r}") from None


def add_scenario_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default=DEFAULT_SCENARIO, help="a Table I preset (default: card)")
    p.add_argument("--length", type=float, metavar="MM", help="part length")
    p.add_argument("--thickness", type=float, metavar="MM", help="part thickness")
    p.add_argument("--delta0", type=_auto_or_float, metavar="MM|auto", help="grasp distance δ0")
    p.add_argument("--theta0", type=_auto_or_float, metavar="DEG|auto", help="initial tilt θ0")
    p.add_argument("--eps1", type=float, metavar="DEG", help="regrasp ends at ψ = 90° − ε1")
    p.add_argument("--eps2", type=float, metavar="DEG", help="the second tilt ends at θ = ε2")
    p.add_argument("--mu-ab", type=float, metavar="MU", help="friction at A and B")
    p.add_argument("--mu-a", type=float, metavar="MU", help="friction at A (finger #1)")
    p.add_argument("--mu-b", type=float, metavar="MU", help="friction at B (finger #2)")
    p.add_argument("--mu-g", type=float, metavar="MU", help="friction at G (the hole)")
    p.add_argument("--rho", type=float, metavar="MM", help="radius of finger #2's fan")
    p.add_argument("--max-opening", type=float, metavar="MM", help="gripper's maximum opening")


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The preset with the command line's overrides, validated together."""
    o: dict[str, dict[str, Any]] = {"part": {}, "plan": {}, "friction": {}, "gripper": {}}
    if args.length is not None:
        o["part"]["length_mm"] = args.length
    if args.thickness is not None:
        o["part"]["thickness_mm"] = args.thickness
    for key, value in (("delta0_mm", args.delta0), ("theta0_deg", args.theta0)):
        if value is not None:
            o["plan"][key] = None if value == "auto" else value
    if args.eps1 is not None:
        o["plan"]["eps1_deg"] = args.eps1
    if args.eps2 is not None:
        o["plan"]["eps2_deg"] = args.eps2
    if args.mu_ab is not None:
        o["friction"]["mu_a"] = o["friction"]["mu_b"] = args.mu_ab
    if args.mu_a is not None:
        o["friction"]["mu_a"] = args.mu_a
    if args.mu_b is not None:
        o["friction"]["mu_b"] = args.mu_b
    if args.mu_g is not None:
        o["friction"]["mu_g"] = args.mu_g
    if args.rho is not None:
        o["gripper"]["rho_mm"] = args.rho
    if args.max_opening is not None:
        o["gripper"]["max_opening_mm"] = args.max_opening
    return load_scenario(args.scenario, {k: v for k, v in o.items() if v})
