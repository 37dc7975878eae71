"""``sdi service``: the cell as a long-running service, driven by ``sdi start``/``abort``/….

```
sdi service (--config cell.toml | --sim [--scenario NAME]) [--socket PATH] [--group G]
            [--log-level L] [--rt-priority N]
```

- ``--config cell.toml``: the real devices that file names; the cell is held (a second
  ``sdi service`` or ``sdi run --config`` on the same file is refused with this one's pid).
- ``--sim``: the built-in simulated cell as a child process (``--scenario``: its first scenario).
- ``--socket``: where to listen (default: the first of ``$SDI_SOCKET``,
  ``$RUNTIME_DIRECTORY/control.sock``, ``/run/sdi-hw/control.sock``,
  ``$XDG_RUNTIME_DIR/sdi-hw/control.sock``); ``--group``: the socket's group (mode 0660).
- ``--log-level``: DEBUG, INFO (default), WARNING, ERROR.
- ``--rt-priority N``: the event loop's thread at ``SCHED_FIFO`` priority N (1-20; the unit's
  ``LimitRTPRIO``); with ``--sim`` the simulated cell's loop too (``sdi_hw.realtime``).

Run records go to ``$STATE_DIRECTORY`` under systemd, else the cell file's ``records_dir``
(``runs`` with ``--sim``). Nothing moves until a ``start`` arrives. See ``docs/service.md``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sdi_hw.logs import LEVELS, configure
from sdi_hw.realtime import add_rt_priority
from sdi_hw.service.paths import listen_path, records_dir
from sdi_hw.service.runner import RunnerFactory, ServiceOptions

HELP = "serve the cell: a long-running process driven by sdi start / abort / retry / status"


def add_arguments(p: argparse.ArgumentParser, name: str = "service") -> None:
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--config", metavar="CELL.TOML", help="a cell file: the real devices")
    which.add_argument("--sim", action="store_true", help="the built-in simulated cell")
    p.add_argument("--scenario", help="with --sim: the simulated cell's first scenario")
    p.add_argument("--socket", metavar="PATH", help="listen here (default: see docs/service.md)")
    p.add_argument("--group", help="the control socket's group (mode 0660)")
    p.add_argument(
        "--log-level",
        type=str.upper,
        choices=LEVELS,
        help="log level (default: INFO)",
    )
    add_rt_priority(p, "the service's event loop (with --sim: the simulated cell's too)")


def options_from_args(args: argparse.Namespace) -> tuple[ServiceOptions, str | None]:
    """The service's options and log level (``--log-level``, else the cell file's
    ``log_level`` if it has one); a bad cell file is a ``ConfigError`` before anything starts."""
    if args.scenario is not None and not args.sim:
        print(
            "sdi service: error: --scenario goes with --sim (a cell file names its own)",
            file=sys.stderr,
        )
        raise SystemExit(2)
    config = None if args.config is None else Path(args.config)
    cell_records, level = None, args.log_level
    if config is not None:
        from sdi_hw.config.cell import load_cell_config

        cfg = load_cell_config(config)
        cell_records = cfg.records_dir
        level = level or cfg.log_level
    options = ServiceOptions(
        config=config,
        sim=bool(args.sim),
        scenario=args.scenario,
        records_dir=records_dir(cell_records, config),
        rt_priority=args.rt_priority,
    )
    return options, level


def run(args: argparse.Namespace, factory: RunnerFactory | None = None) -> int:
    """Serve until SIGTERM / SIGINT; ``factory`` builds the cell's runner (default: the
    runner over the real drivers, ``sdi_hw.service.cell_runner.cell_runner_factory``)."""
    from sdi_hw.service.daemon import run_service

    if factory is None:
        from sdi_hw.service.cell_runner import cell_runner_factory

        factory = cell_runner_factory

    options, level = options_from_args(args)
    configure(level)
    return run_service(
        options,
        factory,
        listen_path(args.socket),
        group=args.group,
    )
