"""``sdi run``: the main job. For now it plans the scenario (the simulated cell comes later)."""

from __future__ import annotations

import argparse

from sdi_hw.cli import plan as plan_cmd


def add_arguments(p: argparse.ArgumentParser, name: str = "run") -> None:
    plan_cmd.add_arguments(p, name)


def run(args: argparse.Namespace) -> int:
    return plan_cmd.run(args)
