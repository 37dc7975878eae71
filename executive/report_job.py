"""A run's PNG report drawn in a child process, so the drawing never holds this one's GIL.

The report reads the whole MCAP record, computes the scenario's force-closure grid and draws
with matplotlib: seconds of Python, and Agg's C++ rasteriser holds the GIL for milliseconds at
a time. In a thread of ``sdi service`` (py-spy: 18 % of the service's GIL samples over a
bench's runs) it took the interpreter from the loop that serves the control socket and the
devices' links while it drew. Here the drawing runs as ``python -m
sdi_hw.executive.report_job`` (the job as one JSON object on stdin), at a lower CPU priority,
killed if the parent dies or the caller is cancelled. A ``start`` still waits for the previous
run's report, as before.
"""

from __future__ import annotations

import asyncio
import json
import sys
from pathlib import Path
from typing import Any

from sdi_hw.children import die_with_parent_niced
from sdi_hw.config.task import Scenario
from sdi_hw.executive.errors import ReportFailed, ReportTimeout
from sdi_hw.report import gamma_levels, render_report

#: The drawer's CPU priority below its parent's (the run's processes come first).
NICE_INCREMENT = 5
#: A report takes a few seconds of CPU; give up after this (s).
REPORT_TIMEOUT_S = 120.0
#: The end of the child's stderr read for the error (its last line is the reason).
_ERR_TAIL_BYTES = 2000


def contact_args(sc: Scenario) -> dict[str, float]:
    """The contact model's arguments for ``sc`` (its friction and the part's aspect ratio)."""
    f = sc.friction
    return {
        "mu_a": f.mu_a,
        "mu_b": f.mu_b,
        "mu_g": f.mu_g,
        "ratio": sc.part.thickness_mm / sc.part.length_mm,
    }


def grasp_map_for(contacts: dict[str, float]) -> Any:
    """The (γ, θ, ψ) force-closure grid for these contacts, as report levels."""
    from sdi_hw.mechanics.contacts import ContactModel
    from sdi_hw.mechanics.grasp_map import grasp_map

    c = contacts
    model = ContactModel(c["mu_a"], c["mu_b"], c["mu_g"], c["ratio"])
    return gamma_levels(grasp_map(model=model))


def scenario_grasp_map(sc: Scenario) -> Any:
    """The scenario's (γ, θ, ψ) force-closure grid from ``sdi_hw.mechanics``, as report levels."""
    return grasp_map_for(contact_args(sc))


async def draw_report_apart(
    sc: Scenario, record_path: Path, png_path: Path, *, timeout_s: float = REPORT_TIMEOUT_S
) -> Path:
    """The PNG report of a closed record, drawn by a child process; ``ReportFailed`` if it
    fails or takes longer than ``timeout_s``. Cancelled, the child is killed first."""
    job = {
        "record": str(record_path),
        "png": str(png_path),
        "title": f"{sc.name}: {sc.title}",
        "contacts": contact_args(sc),
    }
    proc = await asyncio.create_subprocess_exec(
        *(sys.executable, "-m", __name__),
        stdin=asyncio.subprocess.PIPE,
        stdout=asyncio.subprocess.DEVNULL,
        stderr=asyncio.subprocess.PIPE,
        preexec_fn=lambda: die_with_parent_niced(NICE_INCREMENT),
    )
    try:
        async with asyncio.timeout(timeout_s):
            _, err = await proc.communicate(json.dumps(job).encode())
    except BaseException as exc:  # cancelled or timed out: no child left drawing
        if proc.returncode is None:
            proc.kill()
            await asyncio.shield(proc.wait())
        if isinstance(exc, TimeoutError):
            raise ReportTimeout(f"the report took longer than {timeout_s:g} s") from None
        raise
    if proc.returncode != 0:
        lines = err[-_ERR_TAIL_BYTES:].decode(errors="replace").strip().splitlines()
        why = lines[-1] if lines else "no reason given"
        raise ReportFailed(f"the report drawer exited {proc.returncode}: {why}")
    return png_path


def main() -> int:
    """The child: one job from stdin, the PNG written; exit 1 with the reason on one line of
    stderr if it fails."""
    try:
        job = json.loads(sys.stdin.read())
        grasp = grasp_map_for(job["contacts"])
        render_report(job["record"], job["png"], grasp_map=grasp, title=job["title"])
    except Exception as exc:
        print(f"{type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
