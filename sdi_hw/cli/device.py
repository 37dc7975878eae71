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
    "ft300": "sdi_hw.drivers.robotiq.probe_ft",
    "webcam": "sdi_hw.drivers.camera.probe",
}

#: ``sdi probe`` takes the device names of ``sdi fake``; these older names stay as aliases.
PROBE_ALIASES: dict[str, str] = {"ft": "ft300", "camera": "webcam"}


def add_arguments(parser: argparse.ArgumentParser, name: str) -> None:
    table = FAKES if name == "fake" else PROBES
    aliases = {} if name == "fake" else PROBE_ALIASES
    parser.add_argument(
        "device",
        type=lambda d: aliases.get(d, d),
        choices=sorted(table),
        help="which device" + (" (aliases: ft = ft300, camera = webcam)" if aliases else ""),
    )
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="the device's own options")
    parser.set_defaults(_table=table, _verb=name)


def run(args: argparse.Namespace) -> int:
    module = importlib.import_module(args._table[args.device])
    sub = argparse.ArgumentParser(prog=f"sdi {args._verb} {args.device}", description=module.HELP)
    module.add_arguments(sub)
    return int(module.run(sub.parse_args(args.rest)) or 0)
