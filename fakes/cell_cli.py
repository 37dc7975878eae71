"""``sdi sim``: start the whole simulated cell, print its endpoints, serve until SIGINT/SIGTERM."""

from __future__ import annotations

import argparse
import asyncio
import signal
from pathlib import Path

from fakes.cell import SimCell, load_faults
from sdi_hw.cli.output import emit_json, progress
from sdi_hw.config import scenario_names

HELP = "start the simulated cell: every device fake around one MuJoCo world"


def add_arguments(parser: argparse.ArgumentParser, name: str = "sim") -> None:
    parser.add_argument("--scenario", default="card", choices=scenario_names())
    parser.add_argument("--faults", help="TOML file scheduling fault hooks (see docs/world.md)")
    parser.add_argument(
        "--config-out", help="write the drivers' cell configuration for these endpoints here"
    )
    parser.add_argument("--json", action="store_true", help="print the endpoints as one JSON line")


async def serve(cell: SimCell, as_json: bool, config_out: str | None) -> int:
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        endpoints = await cell.start()
        try:
            if config_out:
                await asyncio.to_thread(Path(config_out).write_text, cell.cell_config_toml())
                endpoints = {**endpoints, "config": config_out}
            if as_json:
                emit_json(endpoints)
            else:
                print(cell.cell_config_toml(), end="", flush=True)
            progress(f"simulated cell ({cell.scenario.name}) running; Ctrl-C to stop")
            await stop.wait()
        finally:
            await cell.stop()
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
    progress("simulated cell stopped")
    return 0


def run(args: argparse.Namespace) -> int:
    faults = load_faults(args.faults) if args.faults else []
    cell = SimCell(args.scenario, faults=faults)
    return asyncio.run(serve(cell, args.json, args.config_out))
