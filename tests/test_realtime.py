"""``--rt-priority``: the loop's thread at SCHED_FIFO, the threads and children it starts not.

Each check runs in a thread of its own (scheduling is per thread on Linux), so pytest's own
thread never changes policy.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import pytest

from sdi_hw.realtime import add_rt_priority, loop_thread_realtime

FIFO_RESET = os.SCHED_FIFO | os.SCHED_RESET_ON_FORK


def _in_thread(fn: Any) -> Any:
    out: list[Any] = []
    t = threading.Thread(target=lambda: out.append(fn()))
    t.start()
    t.join(10)
    assert out, "the thread did not finish"
    return out[0]


def _realtime_allowed() -> bool:
    def probe() -> bool:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        except OSError:
            return False
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        return True

    return bool(_in_thread(probe))


def _back_to_normal() -> None:
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def test_the_loop_thread_runs_fifo_and_the_threads_and_children_it_starts_do_not() -> None:
    if not _realtime_allowed():  # a host without the right: refused, and nothing changes
        why, policy = _in_thread(lambda: (loop_thread_realtime(5), os.sched_getscheduler(0)))
        assert why is not None and "refused" in why and policy == os.SCHED_OTHER
        return

    def loop_thread() -> dict[str, Any]:
        why = loop_thread_realtime(5)
        seen: dict[str, Any] = {
            "why": why,
            "loop": (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority),
        }
        thread = _in_thread(lambda: os.sched_getscheduler(0))
        with ThreadPoolExecutor(1) as pool:  # asyncio.to_thread's kind
            worker = pool.submit(os.sched_getscheduler, 0).result(10)
        child = subprocess.run(
            [sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"],
            capture_output=True,
            text=True,
            timeout=30,
            check=True,
        ).stdout.strip()
        _back_to_normal()
        seen.update(thread=thread, worker=worker, child=int(child))
        return seen

    seen = _in_thread(loop_thread)
    assert seen["why"] is None
    assert seen["loop"] == (FIFO_RESET, 5)
    # SCHED_RESET_ON_FORK: every new task starts at normal priority, thread or process.
    assert seen["thread"] == os.SCHED_OTHER
    assert seen["worker"] == os.SCHED_OTHER
    assert seen["child"] == os.SCHED_OTHER


def test_a_refused_priority_says_so_and_runs_on(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    def refuse(*_a: Any) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    why = loop_thread_realtime(20)
    assert why is not None and "refused" in why and "normal priority" in why
    assert "LimitRTPRIO=20" in caplog.text


def test_the_option_takes_1_to_20_only() -> None:
    p = argparse.ArgumentParser(exit_on_error=False)
    add_rt_priority(p, "the loop")
    assert p.parse_args(["--rt-priority", "20"]).rt_priority == 20
    assert p.parse_args([]).rt_priority is None
    for bad in ("0", "21", "x"):
        with pytest.raises(argparse.ArgumentError, match=r"1 to 20|invalid"):
            p.parse_args(["--rt-priority", bad])
