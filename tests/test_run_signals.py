"""``sdi run`` under signals and beside a service: SIGTERM mid-motion aborts safely (exit 143, the
summary printed, the record closed with its summary, the simulated cell's child gone), a second
SIGINT exits at once (130) after the stop was sent, and ``sdi run --config`` is refused while
another process holds that cell file, naming its pid."""

from __future__ import annotations

import asyncio
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sdi_hw.record.reader import read_record
from sdi_hw.service.lock import hold_cell
from sdi_hw.service.paths import lock_dirs

#: A state line of ``sdi run`` without a terminal (``straight_through``) within this (s).
STATE_TIMEOUT_S = 120.0


def _env(tmp_path: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["RUNTIME_DIRECTORY"] = str(tmp_path / "rt")  # the cell locks: this test's own
    return env


def _gone(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return True
    return stat.split(")")[-1].split()[0] == "Z"


class SdiRun:
    """``sdi run --json`` on the simulated cell, its stderr read line by line."""

    def __init__(self, proc: asyncio.subprocess.Process) -> None:
        self.proc = proc
        self.err: list[str] = []

    @classmethod
    async def start(cls, tmp_path: Path, scenario: str) -> SdiRun:
        proc = await asyncio.create_subprocess_exec(
            *(sys.executable, "-m", "sdi_hw.cli.main", "run", "--scenario", scenario, "--json"),
            "--out",
            str(tmp_path / "runs"),
            stdin=asyncio.subprocess.DEVNULL,
            stdout=asyncio.subprocess.PIPE,
            stderr=asyncio.subprocess.PIPE,
            env=_env(tmp_path),
            cwd=tmp_path,
        )
        return cls(proc)

    async def until(self, pattern: str) -> re.Match[str]:
        """Read stderr until a line matches (the progress line of a state, say)."""
        assert self.proc.stderr is not None
        async with asyncio.timeout(STATE_TIMEOUT_S):
            while True:
                line = (await self.proc.stderr.readline()).decode(errors="replace")
                if not line:
                    raise AssertionError(f"no {pattern!r}; stderr: {''.join(self.err)[-2000:]}")
                self.err.append(line)
                m = re.search(pattern, line)
                if m:
                    return m

    async def finish(self, timeout_s: float = 60.0) -> tuple[int, str, str]:
        async with asyncio.timeout(timeout_s):
            out, err = await self.proc.communicate()
        return self.proc.returncode or 0, out.decode(), "".join(self.err) + err.decode()

    def kill(self) -> None:
        if self.proc.returncode is None:
            self.proc.kill()


@pytest.mark.slow
@pytest.mark.timeout(300)
async def test_sigterm_mid_motion_aborts_closes_the_record_and_exits_143(
    tmp_path: Path,
) -> None:
    run = await SdiRun.start(tmp_path, "expedited")
    try:
        child = int((await run.until(r"simulated cell running \(pid (\d+);")).group(1))
        await run.until(r"^approach\s+θ")  # the arm moving to the hole (before any contact)
        await asyncio.sleep(0.5)
        run.proc.send_signal(signal.SIGTERM)
        rc, out, err = await run.finish()
    finally:
        run.kill()
    assert rc == 143, err[-2000:]
    assert "SIGTERM: aborting the run" in err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["state"] == "aborted" and summary["stopped_in"] == "approach", summary
    rec = read_record(summary["record"])
    assert rec.complete  # closed, with its summary
    (last,) = rec.topic("/executive/summary")[-1:]
    assert last["state"] == "aborted" and last["stopped_in"] == "approach"
    assert any("signal SIGTERM" in m.get("message", "") for m in rec.topic("/log"))
    assert _gone(child)


@pytest.mark.slow
@pytest.mark.timeout(300)
async def test_a_second_sigint_exits_at_once_after_the_stop(tmp_path: Path) -> None:
    run = await SdiRun.start(tmp_path, "expedited")
    try:
        child = int((await run.until(r"simulated cell running \(pid (\d+);")).group(1))
        await run.until(r"^locate_part\s+θ")  # the executive runs: the arm moves to its view
        await asyncio.sleep(0.5)
        run.proc.send_signal(signal.SIGINT)
        await run.until(r"SIGINT: aborting the run")
        t0 = time.monotonic()
        run.proc.send_signal(signal.SIGINT)
        rc, _, err = await run.finish(timeout_s=10.0)
    finally:
        run.kill()
    assert rc == 130, err[-2000:]
    assert time.monotonic() - t0 < 5.0
    assert "second SIGINT: exiting at once" in err
    await _exits(child, 15.0)  # the child gets SIGTERM as its parent dies


async def _exits(pid: int, timeout_s: float) -> None:
    """Until process ``pid`` has ended (its pidfd turns readable)."""
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        return
    loop = asyncio.get_running_loop()
    ended = asyncio.Event()
    loop.add_reader(fd, ended.set)
    try:
        async with asyncio.timeout(timeout_s):
            await ended.wait()
    finally:
        loop.remove_reader(fd)
        os.close(fd)


def test_sdi_run_config_is_refused_while_the_cell_is_held(tmp_path: Path) -> None:
    cell = tmp_path / "cell.toml"
    cell.write_text('[ur]\nhost = "127.0.0.1"\n')
    env = _env(tmp_path)
    with hold_cell(cell, dirs=lock_dirs(env)):
        res = subprocess.run(
            [sys.executable, "-m", "sdi_hw.cli.main", "run", "--config", str(cell)],
            capture_output=True,
            text=True,
            timeout=60,
            env=env,
            cwd=tmp_path,
            stdin=subprocess.DEVNULL,
        )
    assert res.returncode == 1, res.stderr
    assert f"the cell {cell} is held by pid {os.getpid()}" in res.stderr
    assert "connecting" not in res.stderr  # refused before any device was touched
