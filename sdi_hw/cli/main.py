"""Entry point of ``sdi``: dispatches to one module per subcommand, imported on demand.

A subcommand module defines ``HELP`` (one line), ``add_arguments(parser)`` and
``run(args) -> int``. ``fake`` and ``probe`` take a DEVICE and hand the rest of the command
line to that device's own module (same three names), so heavy imports happen only when used.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from sdi_hw import __version__
from sdi_hw.errors import SdiError
from sdi_hw.threads import share_gil_for_realtime

COMMANDS: dict[str, str] = {
    "run": "sdi_hw.cli.run",
    "plan": "sdi_hw.cli.plan",
    "map": "sdi_hw.cli.map",
    "fake": "sdi_hw.cli.device",
    "probe": "sdi_hw.cli.device",
    "sim": "sdi_hw.fakes.cell_cli",
    "trials": "sdi_hw.cli.trials_command",
    "service": "sdi_hw.cli.service",
    "status": "sdi_hw.cli.control",
    "start": "sdi_hw.cli.control",
    "abort": "sdi_hw.cli.control",
    "retry": "sdi_hw.cli.control",
    "recover": "sdi_hw.cli.control",
    "calibrate": "sdi_hw.cli.calibrate",
    "teach": "sdi_hw.cli.teach",
    "selftest": "sdi_hw.cli.selftest",
}

HELPS: dict[str, str] = {
    "run": "run the main job: one insertion (on the simulated cell unless --config)",
    "plan": "plan an insertion: delta0, theta bounds, theta0 and the (theta, psi) path",
    "map": "write the grasp map (force-closure regions over theta-psi for each gamma)",
    "fake": "start one device fake alone (ur, gripper, ft300, webcam)",
    "probe": "connect to a real or fake device and report (ur, gripper, ft300, webcam)",
    "sim": "start the simulated cell: every device fake around one MuJoCo world",
    "trials": "run N insertions with randomised noise, positioning error and friction",
    "service": "serve the cell: a long-running process driven by the commands below (systemd)",
    "status": "the service's state, current run, device links and last runs (--watch: follow)",
    "start": "ask the service to start a run (--wait: until it ends)",
    "abort": "ask the service to abort the run now (returns once the arm is stopping)",
    "retry": "ask the service to retry after an abort or a fault (--wait: until it ends)",
    "recover": "ask the service to recover the arm after a protective stop",
    "calibrate": "calibrate the cell (ft, tcp, gripper) and update its file",
    "teach": "store the arm's current pose in the cell file's [poses] (nothing moves)",
    "selftest": "commission the cell: each device's link, rates, noise and a guarded move",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sdi", description="Shallow-depth insertion cell.")
    parser.add_argument("--version", action="version", version=f"sdi-hw {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        sub.add_parser(name, help=HELPS[name], add_help=False)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv or argv[0] not in COMMANDS:
        parser.parse_args(argv)  # prints usage / help / version, or an error
        return 2
    name, rest = argv[0], argv[1:]
    module = importlib.import_module(COMMANDS[name])
    sub = argparse.ArgumentParser(prog=f"sdi {name}", description=HELPS[name])
    module.add_arguments(sub, name)
    args = sub.parse_args(rest)
    share_gil_for_realtime()  # the drivers' loops beside camera, FT 300 and recorder threads
    try:
        return int(module.run(args) or 0)
    except SdiError as exc:
        print(f"sdi {name}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"sdi {name}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
