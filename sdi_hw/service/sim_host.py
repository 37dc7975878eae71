"""``sdi service --sim``: the simulated cell as the service's child, one scenario at a time.

``SimHost.start(scenario)`` starts ``sdi_hw.fakes.cell_process.SimChild`` (its own session,
SIGTERM if the service dies) and returns the drivers' cell configuration and the hand camera's
view poses; ``stop`` ends it. A ``start`` for another scenario stops the child and starts a new
one, and so does every ``start`` after a run (the part is back in its holder, as an operator
would put it back on a real cell). Each child leaves, in ``<records>/sim/``, its log and, once
stopped, its ground truth (``SimCell.final_report``: the world's outcome and the fake
controller's motion events, stamped with the system's monotonic clock),
``<time>-<scenario>.log`` and ``.json``.
"""

from __future__ import annotations

import asyncio
import json
import logging
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from sdi_hw.config.cell import CellConfig, load_cell_config
from sdi_hw.config.commissioning import flange_views
from sdi_hw.fakes.cell_process import SimChild
from sdi_hw.logs import event

log = logging.getLogger(__name__)

Views = Mapping[str, Sequence[float]]


class SimHost:
    """The simulated cell's child process, rebuilt per scenario; files in ``records_dir/sim``."""

    def __init__(self, records_dir: Path, rt_priority: int | None = None) -> None:
        self.folder = Path(records_dir) / "sim"
        self.rt_priority = rt_priority
        self.child: SimChild | None = None
        #: A run has used this child (its part is no longer in its holder).
        self.used = False
        self._stem: Path | None = None

    @property
    def scenario(self) -> str | None:
        return None if self.child is None else self.child.scenario

    @property
    def pid(self) -> int | None:
        return None if self.child is None else self.child.pid

    @property
    def alive(self) -> bool:
        c = self.child
        return c is not None and c.proc is not None and c.proc.returncode is None

    def fresh_for(self, scenario: str) -> bool:
        """Running ``scenario``, alive, its part still in its holder (no run yet)."""
        return self.alive and not self.used and self.scenario == scenario

    async def start(self, scenario: str) -> tuple[CellConfig, Views]:
        """A new child for ``scenario`` (after stopping the one running): its cell file and
        the camera's view poses. ``SimCellError`` when it does not come up."""
        await self.stop()
        self.folder.mkdir(parents=True, exist_ok=True)
        stem = self.folder / f"{time.strftime('%Y%m%d-%H%M%S')}-{scenario}"
        child = SimChild(
            scenario,
            log_path=stem.with_suffix(".log"),
            # The ground truth also written by the child itself: it survives this process's
            # exit at once (a second signal), when no one reads the child's stdout.
            extra_args=[
                "--final-out",
                str(stem.with_suffix(".json")),
                *([] if self.rt_priority is None else ["--rt-priority", str(self.rt_priority)]),
            ],
        )
        self.child, self._stem, self.used = child, stem, False
        await child.start()
        event(log, "simulated cell started", scenario=scenario, pid=child.pid, log=child.log_path)
        cfg = load_cell_config(child.config_path)
        return cfg, flange_views(cfg.poses)

    async def stop(self) -> None:
        """Stop the child (idempotent) and keep its ground truth beside its log."""
        child, stem = self.child, self._stem
        self.child = self._stem = None
        if child is None:
            return
        final = await child.stop()
        if final is not None and stem is not None:
            path = stem.with_suffix(".json")
            await asyncio.to_thread(path.write_text, json.dumps(final) + "\n")
            world = final.get("world", {})
            event(
                log,
                "simulated cell stopped",
                scenario=child.scenario,
                inserted=world.get("part_inserted"),
                dropped=world.get("part_dropped"),
                truth=path,
            )
        else:
            event(log, "simulated cell stopped", scenario=child.scenario)
