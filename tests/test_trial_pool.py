"""Where trials run (``sdi_hw/cli/trial_pool.py``): the same seeded trials on ``--jobs`` worker
processes and on a local Dask cluster of two workers give the same draws and the same
verdicts; a wrong scheduler address and a missing extra are refused, named.

The trials here are a stand-in (a verdict drawn from the trial's own draw, no simulated cell):
what is tested is where the draws go and what comes back, not an insertion.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Any

import pytest

from sdi_hw.cli import trial_pool, trials
from sdi_hw.errors import ConfigError

distributed = pytest.importorskip("distributed")


def stand_in(name: str, seed: int, index: int, out_dir: str) -> dict[str, Any]:
    """``run_one``'s shape: the trial's draw, and a verdict that depends on it alone."""
    d = trials.trial_draw(seed, index)
    ok = d.camera_noise < 2.0
    return {
        "trial": index + 1,
        "success": ok,
        "state": "done" if ok else "fault",
        "fault": None if ok else "stand-in: camera noise over 2 grey levels",
        "draw": asdict(d),
        "pid": os.getpid(),
    }


@pytest.fixture
def cluster() -> Iterator[Any]:
    # Two workers of one thread each, as a trial wants (processes=False: in this process, so
    # the stand-in needs no import on the workers' side; run_one's own path is the same call).
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as c:
        yield c


def _verdicts(row: dict[str, Any]) -> list[tuple[int, bool, dict[str, Any]]]:
    return [(t["trial"], t["success"], t["draw"]) for t in row["trials"]]


@pytest.mark.timeout(120)
def test_a_cluster_gives_the_draws_and_verdicts_of_jobs(tmp_path: Path, cluster: Any) -> None:
    n, seed = 8, 5
    here = trials.run_trials("card", n, seed, tmp_path, jobs=2, runner=stand_in)
    there = trials.run_trials(
        "card", n, seed, tmp_path, scheduler=cluster.scheduler_address, runner=stand_in
    )
    assert _verdicts(here) == _verdicts(there)
    assert [t["trial"] for t in there["trials"]] == list(range(1, n + 1))
    assert (there["successes"], there["n"]) == (here["successes"], here["n"])
    assert 0 < here["successes"] < n  # the stand-in's verdicts differ by draw: a real check
    # --jobs ran them in other processes; the cluster's workers here, in this one.
    assert {t["pid"] for t in here["trials"]} - {os.getpid()}
    assert {t["pid"] for t in there["trials"]} == {os.getpid()}


def test_a_scheduler_that_is_not_there_is_refused_named(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(trial_pool, "CONNECT_TIMEOUT_S", 1.0)
    with pytest.raises(ConfigError, match=r"--scheduler tcp://127\.0\.0\.1:9: no Dask scheduler"):
        with trial_pool.trial_pool(1, "tcp://127.0.0.1:9"):
            pass


def test_without_the_cluster_extra_the_scheduler_is_refused(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed
    with pytest.raises(ConfigError, match=r"pip install 'sdi-hw\[cluster\]'"):
        with trial_pool.trial_pool(1, "tcp://127.0.0.1:8786"):
            pass


def test_a_trial_that_does_not_end_is_stopped_and_counted_failed(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """A trial hung in its teardown (session 13) held its whole row: each is now bounded."""
    import asyncio

    async def hangs(*args: Any, **kwargs: Any) -> None:
        await asyncio.Event().wait()

    monkeypatch.setattr(trials, "insert_once", hangs)
    monkeypatch.setattr(trials, "TRIAL_TIMEOUT_S", 0.05)
    row = trials.run_one("card", 1, 0, str(tmp_path))
    assert row["success"] is False
    assert row["error"] == "TimeoutError: the trial did not end within 0.05 s"
