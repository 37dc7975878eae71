"""The operator's terminal during a run: one live progress line, and single keys (``operate``);
without a terminal, one line per state entered (``straight_through``).

Keys: ``a`` abort, ``r`` retry (after an abort or a fault), ``q`` quit (aborting first if the
run is still going). In raw mode Ctrl-C arrives as a key, not as SIGINT, and it aborts too.
Keys are read with prompt_toolkit's input layer (raw mode, attached to the event loop), so a
key press reaches ``Executive.request_abort`` without a thread and without waiting for Enter.
"""

from __future__ import annotations

import asyncio
import sys
from collections.abc import Callable
from typing import Any, TextIO

from prompt_toolkit.input import Input, create_input
from prompt_toolkit.keys import Keys

from sdi_hw.executive.errors import ExecutiveError
from sdi_hw.executive.machine import Executive, RunSummary
from sdi_hw.output import progress as print_progress

#: Progress line refresh: 5 Hz reads comfortably and costs nothing.
PROGRESS_PERIOD_S = 0.2
#: How often the run without a terminal looks for a new state to print (s).
STATE_POLL_S = 0.1

ABORT_KEYS = frozenset({"a", "A", Keys.ControlC.value})
RETRY_KEYS = frozenset({"r", "R"})
QUIT_KEYS = frozenset({"q", "Q"})


def progress_line(snap: dict[str, Any]) -> str:
    """``state  θ  ψ  |F|  elapsed`` in one line."""
    force = snap.get("force_n")
    f = "   -  " if force is None else f"{force:6.1f}"
    return (
        f"{snap['state']:<12} θ {snap['theta_deg']:5.1f}°  ψ {snap['psi_deg']:5.1f}°  "
        f"|F| {f} N  {snap['elapsed_s']:6.1f} s"
    )


def where_it_stopped(summary: RunSummary) -> str:
    if summary.state == "done":
        return "done"
    text = f"{summary.state} in {summary.stopped_in}"
    if summary.fault:
        text += f": {summary.fault['kind']}: {summary.fault['error']}"
    return text


async def operate(
    ex: Executive,
    *,
    inp: Input | None = None,
    out: TextIO | None = None,
    on_summary: Callable[[RunSummary], None] | None = None,
    stop: asyncio.Event | None = None,
) -> RunSummary:
    """Run ``ex`` under the operator's keys until it is done or the operator quits; once
    ``stop`` is set (the caller has aborted the run: ``sdi run`` on a signal), until the run
    stands still, whatever the keys."""
    out = out or sys.stderr
    inp = inp or create_input()
    keys: asyncio.Queue[str] = asyncio.Queue()
    tty = out.isatty()

    def on_keys() -> None:
        for kp in inp.read_keys():
            key = kp.key
            keys.put_nowait(key.value if isinstance(key, Keys) else str(key))

    def show(line: str, final: bool = False) -> None:
        if tty:
            out.write("\r" + line + "\x1b[K" + ("\n" if final else ""))
        elif final:
            out.write(line + "\n")
        out.flush()

    running: list[asyncio.Task[RunSummary]] = []

    async def retry() -> RunSummary:
        try:
            return await ex.request_retry()
        except ExecutiveError as exc:  # e.g. the arm is still protective-stopped
            show(f"retry refused: {exc}", final=True)
            return ex.summary()

    async def progress() -> None:
        while True:
            if running and not running[-1].done():
                show(progress_line(ex.snapshot()))
            await asyncio.sleep(PROGRESS_PERIOD_S)

    with inp.raw_mode(), inp.attach(on_keys):
        run: asyncio.Task[RunSummary] = asyncio.create_task(ex.run())
        running.append(run)
        ticker = asyncio.create_task(progress())
        stopped = asyncio.create_task((stop or asyncio.Event()).wait())
        shown: asyncio.Task[RunSummary] | None = None  # the run whose summary was shown
        try:
            while True:
                key_task = asyncio.create_task(keys.get())
                # Once the run has ended (and its summary was shown) only a key can move on:
                # waiting on the finished run too would return at once, over and over.
                waiting = {key_task} if run.done() and shown is run else {run, key_task}
                done, _ = await asyncio.wait(
                    {*waiting, stopped}, return_when=asyncio.FIRST_COMPLETED
                )
                key = key_task.result() if key_task in done else None
                if key_task not in done:
                    key_task.cancel()
                if stopped in done:
                    summary = await run
                    show(where_it_stopped(summary), final=True)
                    return summary
                if run.done():
                    summary = run.result()
                    shown = run
                    if key is None:
                        show(progress_line(ex.snapshot()), final=True)
                        show(where_it_stopped(summary), final=True)
                        if on_summary is not None:
                            on_summary(summary)
                    if summary.state == "done":
                        return summary
                    if key is None:
                        show("press r to retry, q to quit", final=True)
                        continue
                    if key in RETRY_KEYS:
                        run = asyncio.create_task(retry())
                        running.append(run)
                    elif key in QUIT_KEYS or key in ABORT_KEYS:
                        return summary
                    continue
                if key in ABORT_KEYS:
                    await ex.request_abort(f"operator key {key!r}")
                elif key in QUIT_KEYS:
                    await ex.request_abort("operator quit")
                    summary = await run
                    show(where_it_stopped(summary), final=True)
                    return summary
        finally:
            ticker.cancel()
            stopped.cancel()
            await asyncio.gather(ticker, stopped, return_exceptions=True)
            if not run.done():
                await ex.request_abort("console closed")
                await asyncio.gather(run, return_exceptions=True)


async def straight_through(ex: Executive) -> RunSummary:
    """No terminal: run to the end, one stderr line per state entered."""

    async def states() -> None:
        last = None
        while True:
            snap = ex.snapshot()
            if snap["state"] != last:
                last = snap["state"]
                print_progress(progress_line(snap))
            await asyncio.sleep(STATE_POLL_S)

    ticker = asyncio.create_task(states())
    try:
        return await ex.run()
    finally:
        ticker.cancel()
        await asyncio.gather(ticker, return_exceptions=True)
