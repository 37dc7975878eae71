"""``sdi fake DEVICE`` and ``sdi probe DEVICE``: hand over to the device's own module."""

from __future__ import annotations

import argparse
import importlib

FAKES: dict[str, str] = {
    "ur": "sdi_hw.fakes.ur.cli",
    "gripper": "sdi_hw.fakes.robotiq.gripper_cli",
    "ft300": "sdi_hw.fakes.robotiq.ft300_cli",
    "webcam": "sdi_hw.fakes.webcam.cli",
}

PROBES: dict[str, str] = {
    "ur": "sdi_hw.drivers.ur.probe",
    "gripper": "sdi_hw.drivers.robotiq.probe_gripper",
    "ft": "sdi_hw.drivers.robotiq.probe_ft",
    "camera": "sdi_hw.drivers.camera.probe",
}


def add_arguments(parser: argparse.ArgumentParser, name: str) -> None:
    table = FAKES if name == "fake" else PROBES
    parser.add_argument("device", choices=sorted(table), help="which device")
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="the device's own options")
    parser.set_defaults(_table=table, _verb=name)


def run(args: argparse.Namespace) -> int:
    module = importlib.import_module(args._table[args.device])
    sub = argparse.ArgumentParser(prog=f"sdi {args._verb} {args.device}", description=module.HELP)
    module.add_arguments(sub)
    return int(module.run(sub.parse_args(args.rest)) or 0)
