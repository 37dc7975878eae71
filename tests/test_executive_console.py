"""The operator console: keys through prompt_toolkit's (pipe) input reach the executive."""

from __future__ import annotations

import asyncio
import io

from prompt_toolkit.input import create_pipe_input
from test_executive_machine import RUN_TIMEOUT_S, setup

from sdi_hw.executive.console import operate, progress_line, where_it_stopped


async def test_a_aborts_where_it_is_then_r_retries_to_the_end():
    _sc, cell, _sink, ex = setup("card")
    cell.block_from = "tilt"
    out = io.StringIO()
    seen: list[str] = []
    with create_pipe_input() as inp:

        def on_summary(s):
            seen.append(where_it_stopped(s))
            if s.state == "aborted":
                cell.block_from = None
                inp.send_text("r")

        task = asyncio.create_task(operate(ex, inp=inp, out=out, on_summary=on_summary))
        try:
            async with asyncio.timeout(RUN_TIMEOUT_S):
                await cell.blocked.wait()
                inp.send_text("a")
                summary = await task
        finally:
            await ex.close()
    assert seen[0] == "aborted in tilt"
    assert summary.success and summary.attempts == 2
    text = out.getvalue()
    assert "aborted in tilt" in text and "press r to retry" in text


async def test_q_while_running_aborts_and_returns():
    _sc, cell, _sink, ex = setup("card")
    cell.block_from = "regrasp"
    out = io.StringIO()
    with create_pipe_input() as inp:
        task = asyncio.create_task(operate(ex, inp=inp, out=out))
        try:
            async with asyncio.timeout(RUN_TIMEOUT_S):
                await cell.blocked.wait()
                inp.send_text("q")
                summary = await task
        finally:
            await ex.close()
    assert summary.state == "aborted" and summary.stopped_in == "regrasp"
    assert ("arm", "stop") in [(d, c) for d, c, _ in cell.calls]


async def test_ctrl_c_in_raw_mode_aborts():
    _sc, cell, _sink, ex = setup("card")
    cell.block_from = "contact_g"
    with create_pipe_input() as inp:

        def on_summary(s):
            inp.send_text("q")

        task = asyncio.create_task(operate(ex, inp=inp, out=io.StringIO(), on_summary=on_summary))
        try:
            async with asyncio.timeout(RUN_TIMEOUT_S):
                await cell.blocked.wait()
                inp.send_text("\x03")
                summary = await task
        finally:
            await ex.close()
    assert summary.state == "aborted" and summary.stopped_in == "contact_g"


def test_progress_line_shape():
    line = progress_line(
        {"state": "regrasp", "theta_deg": 30.0, "psi_deg": 41.5, "force_n": 3.25, "elapsed_s": 12.0}
    )
    assert line.startswith("regrasp") and "θ  30.0°" in line and "ψ  41.5°" in line
    assert "|F|    3.2 N" in line or "|F|    3.3 N" in line
