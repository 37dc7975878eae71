"""``sdi calibrate …`` run as an operator runs it, a child process, for the tests of the
procedures on the simulated cell: its exit code, its ``--json`` result and its stderr."""

from __future__ import annotations

import asyncio
import json
import sys
from pathlib import Path
from typing import Any


async def calibrate_cli(*args: str, timeout_s: float) -> tuple[int, dict[str, Any] | None, str]:
    """``sdi calibrate ARGS`` → (exit code, the last stdout line as JSON or None, stderr);
    killed when it outlives ``timeout_s``."""
    cmd = [sys.executable, "-m", "sdi_hw.cli.main", "calibrate", *args]
    proc = await asyncio.create_subprocess_exec(
        *cmd, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE
    )
    try:
        async with asyncio.timeout(timeout_s):
            out, err = await proc.communicate()
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()
    lines = out.decode().splitlines()
    return proc.returncode or 0, json.loads(lines[-1]) if lines else None, err.decode()


def record_and_png(result: dict[str, Any]) -> tuple[dict[str, Any], int]:
    """The calibration record written and the size of its PNG."""
    return json.loads(Path(result["record"]).read_text()), Path(result["png"]).stat().st_size
