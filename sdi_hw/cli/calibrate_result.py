"""What every ``sdi calibrate`` procedure's run does with its result: ``--check`` (compare
with the file, exit 1 when off), ``--write`` (update the file in place), ``--json`` (one
object: the result, its id, record and PNG, what was written or checked)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Protocol

from sdi_hw.calibration.cell_file import update_cell_file
from sdi_hw.config.cell import CellConfig
from sdi_hw.output import emit_json, progress


class Calibration(Protocol):
    """A procedure's result as the run uses it."""

    @property
    def png(self) -> Path: ...

    def to_json(self) -> dict[str, Any]: ...
    def check_against(self, cfg: CellConfig) -> dict[str, Any]: ...
    def file_updates(self) -> dict[tuple[str, ...], Any]: ...


def finish(
    args: argparse.Namespace, cfg_path: Path, cfg: CellConfig, cal: Calibration, what: str
) -> int:
    """Check, write and print ``cal`` as ``args`` ask (``what``: what ``--write`` writes, for
    the progress line); the exit code."""
    out: dict[str, Any] = {**cal.to_json(), "png": str(cal.png), "written": False}
    code = 0
    if args.check:
        out["check"] = cal.check_against(cfg)
        code = 0 if out["check"]["ok"] else 1
        progress("check: " + ("within the figures" if code == 0 else f"OFF: {out['check']}"))
    if args.write:
        update_cell_file(cfg_path, cal.file_updates())
        out["written"] = True
        progress(f"wrote {what} to {cfg_path}")
    if args.json:
        emit_json(out)
    return code
