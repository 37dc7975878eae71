"""Real-time scheduling for the thread that runs a process's event loop (``--rt-priority``).

On a shared PC an event loop that serves a 500 Hz stream and an operator's abort waits for the
CPU behind whatever else is runnable: that wait, not the loop's own work, is the tail of the
abort and ``status`` latencies (``bench/service.py``). ``SCHED_FIFO`` lets the loop's thread
run the moment it wakes, as a real controller's control thread and ur_rtde's ``rt_priority``
do. Only that thread: with ``SCHED_RESET_ON_FORK`` every thread it starts afterwards (tag
detection, the record's compression, planning in ``asyncio.to_thread``, the camera's capture)
and every child process (the simulated cell, the report) begins at normal priority, so a
computation of seconds never holds a core against the rest of the machine (the kernel resets
a new task's policy, thread or process: ``tests/test_realtime.py``).

Needs the right to it: root, ``CAP_SYS_NICE``, or an ``RLIMIT_RTPRIO`` at least the priority
(the unit's ``LimitRTPRIO=``, docs/deploy.md). Refused, the process runs on at normal priority
and says so.
"""

from __future__ import annotations

import argparse
import logging
import os

log = logging.getLogger(__name__)

#: The highest priority ``--rt-priority`` takes (the unit's ``LimitRTPRIO``). A real
#: controller's control thread and the kernel's threaded interrupts run higher (50).
MAX_PRIORITY = 20


def check_priority(priority: int) -> int:
    """``priority`` if it is 1..``MAX_PRIORITY``; a ``ValueError`` saying the range else."""
    if not 1 <= priority <= MAX_PRIORITY:
        raise ValueError(f"real-time priority {priority}: 1 to {MAX_PRIORITY}")
    return priority


def _priority_arg(text: str) -> int:
    try:
        return check_priority(int(text))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_rt_priority(p: argparse.ArgumentParser, what: str) -> None:
    """``--rt-priority N`` (default: normal scheduling)."""
    p.add_argument(
        "--rt-priority",
        type=_priority_arg,
        metavar="N",
        help=f"run {what} at SCHED_FIFO priority N (1-{MAX_PRIORITY}; default: normal)",
    )


def loop_thread_realtime(priority: int) -> str | None:
    """Run the calling thread (call it from the event loop's) under ``SCHED_FIFO`` at
    ``priority``, the threads and processes it starts at normal; None, or why it was refused."""
    check_priority(priority)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(priority))
    except (OSError, AttributeError) as exc:
        why = f"real-time priority {priority} refused ({exc}); running at normal priority"
        log.warning("%s: allow it with LimitRTPRIO=%d in the unit (docs/deploy.md)", why, priority)
        return why
    log.info("event loop at real-time priority %d (SCHED_FIFO)", priority)
    return None
