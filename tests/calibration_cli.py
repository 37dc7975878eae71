"""``sdi …`` run as an operator runs it, a child process, for the tests of the procedures on
the simulated cell and ``bench/calibrated_run.py``: its exit code, its ``--json`` result and
its stderr."""

from __future__ import annotations

import asyncio
import json
import sys
from pathlib import Path
from typing import Any


async def sdi_cli(*args: str, timeout_s: float) -> tuple[int, str, str]:
    """``sdi ARGS`` as a child → (exit code, stdout, stderr); killed when it outlives
    ``timeout_s``."""
    cmd = [sys.executable, "-m", "sdi_hw.cli.main", *args]
    proc = await asyncio.create_subprocess_exec(
        *cmd,
        stdin=asyncio.subprocess.DEVNULL,
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.PIPE,
    )
    try:
        async with asyncio.timeout(timeout_s):
            out, err = await proc.communicate()
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()
    return proc.returncode or 0, out.decode(), err.decode()


async def calibrate_cli(*args: str, timeout_s: float) -> tuple[int, dict[str, Any] | None, str]:
    """``sdi calibrate ARGS`` → (exit code, the last stdout line as JSON or None, stderr)."""
    code, out, err = await sdi_cli("calibrate", *args, timeout_s=timeout_s)
    lines = out.splitlines()
    return code, json.loads(lines[-1]) if lines else None, err


def record_and_png(result: dict[str, Any]) -> tuple[dict[str, Any], int]:
    """The calibration record written and the size of its PNG."""
    return json.loads(Path(result["record"]).read_text()), Path(result["png"]).stat().st_size
