"""The real ``sdi service --sim`` (the simulated cell as its child, the real drivers, the
executive) under a test playing systemd, driven by ``sdi`` commands in processes of their own:
READY, WATCHDOG pings, ``sdi start``, ``sdi status --json``, ``sdi abort`` in tilt (the run
aborted there, the arm stopped), ``sdi retry --wait`` (the run completes), a ``start`` for
another scenario (a new simulated cell), STOPPING and exit 0 on SIGTERM; SIGTERM during the
regrasp aborts the run, closes its record with its summary and leaves no child process; a
second SIGTERM right after the first exits at once (143), after the arm's stop went out (the
fake controller's ``decel_start``, a ``stopl``), with no child left. And
with a cell file whose devices are all missing, READY comes all the same, each device down
with the reason, and a ``start`` is refused naming them.

The card scenario: its searches go at one speed, so a loaded 2-core machine does not turn
contact G into a protective stop (the expedited card's fast stretch sometimes does); one run
is ~60 s here.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import sys
import time
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

import pytest
from doubles.dead_cell import dead_cell_file
from doubles.systemd import Service, launch, stop_all

from sdi_hw.record.reader import read_record
from sdi_hw.service.client import Client
from sdi_hw.service.status import RunInfo, Status

SCENARIO = "card"
#: The simulated cell's start and every device's connection, then READY.
READY_S = 120.0
#: One step of a run on a busy machine (a view move and the frames, a grasp, a phase).
STEP_S = 120.0
#: WATCHDOG_USEC: a ping every 100 ms.
WATCHDOG_USEC = 200_000


@pytest.fixture
async def services() -> AsyncIterator[list[Service]]:
    started: list[Service] = []
    yield started
    await stop_all(started)


async def start_service(services: list[Service], tmp_path: Path) -> Service:
    """The service, READY, and every device up (READY does not wait for a device that is
    down: on a loaded machine a serial line's glitch may need the service's next try)."""
    svc = await launch(
        services,
        tmp_path,
        ["-m", "sdi_hw.cli.main", "service", "--sim", "--scenario", SCENARIO],
        watchdog_usec=WATCHDOG_USEC,
        wait_s=READY_S,
    )
    try:
        async with asyncio.timeout(STEP_S), await Client.connect(svc.socket) as client:
            async for status in client.watch():
                if status.cell.devices and all(d.connected for d in status.cell.devices):
                    return svc
    except TimeoutError:
        raise AssertionError(f"a device stayed down: {await status_json(svc)}") from None
    raise AssertionError("the watch ended")  # pragma: no cover


async def sdi(svc: Service, *args: str) -> tuple[int, str, str]:
    """One ``sdi`` command in a process of its own, against this service's socket."""
    proc = await asyncio.create_subprocess_exec(
        *(sys.executable, "-m", "sdi_hw.cli.main", *args, "--socket", str(svc.socket)),
        stdin=asyncio.subprocess.DEVNULL,
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.PIPE,
    )
    async with asyncio.timeout(STEP_S * 2):
        out, err = await proc.communicate()
    return proc.returncode or 0, out.decode(), err.decode()


async def status_json(svc: Service) -> dict[str, Any]:
    rc, out, err = await sdi(svc, "status", "--json")
    assert rc == 0, err
    return json.loads(out)


async def watch_until(svc: Service, cond: Callable[[RunInfo], bool], what: str) -> Status:
    """Follow the service's updates until the current run meets ``cond``."""
    try:
        async with asyncio.timeout(STEP_S), await Client.connect(svc.socket) as client:
            async for status in client.watch():
                run = status.cell.run
                if run is not None and cond(run):
                    return status
    except TimeoutError:
        raise AssertionError(f"no {what}: {await status_json(svc)}") from None
    raise AssertionError("the watch ended")  # pragma: no cover


def children(pid: int) -> list[int]:
    """The processes whose parent is ``pid``."""
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry))
    return out


def gone(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return True
    return stat.rsplit(")", 1)[1].split()[0] == "Z"


@pytest.mark.slow
@pytest.mark.timeout(420)
async def test_start_status_abort_in_tilt_retry_to_done_and_stop(
    tmp_path: Path, services: list[Service]
) -> None:
    svc = await start_service(services, tmp_path)
    systemd = svc.systemd
    ((t_ready, ready),) = [(t, m) for t, m in systemd.messages if "READY=1" in m]
    assert all(f"{d} " in ready for d in ("arm", "gripper", "ft300", "camera")), ready
    assert svc.socket.stat().st_mode & 0o777 == 0o660
    await systemd.wait_for(lambda: len(systemd.times("WATCHDOG=1", t_ready)) >= 5, "pings")

    rc, out, err = await sdi(svc, "start")
    assert (rc, out) == (0, f"start accepted: run r1 ({SCENARIO})\n"), err
    status = await status_json(svc)
    assert status["cell"]["run"]["id"] == "r1" and status["cell"]["run"]["state"] != "done"

    await watch_until(svc, lambda r: r.state == "tilt" and r.arm == "moving", "tilt, moving")
    rc, out, err = await sdi(svc, "abort")
    assert rc == 0 and out.startswith("abort sent: r1: aborted in tilt"), (out, err)
    await watch_until(svc, lambda r: r.arm == "stopped", "the arm at rest")
    run = (await status_json(svc))["cell"]["run"]
    assert (run["state"], run["stopped_in"], run["arm"]) == ("aborted", "tilt", "stopped"), run
    assert run["reason"] == "operator (sdi abort)" and run["attempt"] == 1
    assert any("cell stopped" in s and "run r1 (card) aborted" in s for s in systemd.statuses())

    rc, out, err = await sdi(svc, "retry", "--wait", "--json")
    final = json.loads(out)
    assert rc == 0, err[-2000:]
    assert (final["id"], final["state"], final["success"], final["attempt"]) == (
        "r1",
        "done",
        True,
        2,
    ), final
    rec = read_record(final["record"])
    assert rec.complete
    states = [m["to"] for m in rec.topic("/executive/state")]
    assert "aborted" in states and states[-1] == "done"  # both attempts in one record
    assert [s["state"] for s in rec.topic("/executive/summary")] == ["aborted", "done"]

    # A start for another scenario rebuilds the simulated cell (a new child) for it.
    first = children(svc.proc.pid)
    assert first  # the simulated cell
    rc, out, err = await sdi(svc, "start", "--scenario", "expedited")
    assert (rc, out) == (0, "start accepted: run r2 (expedited)\n"), err
    status = await status_json(svc)
    assert status["cell"]["cell"] == "sim:expedited"
    assert all(gone(pid) for pid in first)
    second = children(svc.proc.pid)
    assert second and not set(second) & set(first)
    rc, out, err = await sdi(svc, "abort")
    assert rc == 0, err

    svc.proc.send_signal(signal.SIGTERM)
    assert await svc.exit_code() == 0
    assert systemd.times("STOPPING=1")
    assert all(gone(pid) for pid in second)
    assert not svc.socket.exists()


@pytest.mark.slow
@pytest.mark.timeout(420)
async def test_sigterm_in_the_regrasp_aborts_closes_the_record_and_leaves_no_child(
    tmp_path: Path, services: list[Service]
) -> None:
    svc = await start_service(services, tmp_path)
    rc, _, err = await sdi(svc, "start")
    assert rc == 0, err
    status = await watch_until(
        svc, lambda r: r.state == "regrasp" and r.arm == "moving", "regrasp, moving"
    )
    record = status.cell.run.record if status.cell.run else None
    pids = children(svc.proc.pid)
    assert pids and record
    svc.proc.send_signal(signal.SIGTERM)
    assert await svc.exit_code() == 0
    assert svc.systemd.times("STOPPING=1")
    err = await svc.stderr()
    assert "run state=aborted run=r1" in err and "why='SIGTERM: the service is stopping'" in err
    rec = read_record(record)
    assert rec.complete  # closed with its summary
    (last,) = rec.topic("/executive/summary")
    assert (last["state"], last["stopped_in"]) == ("aborted", "regrasp")
    assert all(gone(pid) for pid in pids)
    truth = list((tmp_path / "runs" / "sim").glob("*.json"))
    assert truth and json.loads(truth[0].read_text())["stopped"]  # the child's last word


async def until_gone(pids: list[int], what: str) -> None:
    """Until every one of ``pids`` has exited (polled: another process's end has no event)."""
    try:
        async with asyncio.timeout(STEP_S):
            while not all(gone(pid) for pid in pids):  # noqa: ASYNC110 - other processes
                await asyncio.sleep(0.1)
    except TimeoutError:
        raise AssertionError(f"{what} still running: {[p for p in pids if not gone(p)]}") from None


@pytest.mark.slow
@pytest.mark.timeout(420)
async def test_a_second_sigterm_exits_at_once_after_the_stop_was_sent(
    tmp_path: Path, services: list[Service]
) -> None:
    svc = await start_service(services, tmp_path)
    rc, _, err = await sdi(svc, "start")
    assert rc == 0, err
    # The first motion (the view of the part): the less of the run a loaded host can fault.
    await watch_until(svc, lambda r: not r.ended and r.arm == "moving", "the arm moving")
    pids = children(svc.proc.pid)
    assert pids  # the simulated cell
    t_first = time.monotonic()  # the system's clock: the fake controller stamps with it too
    svc.proc.send_signal(signal.SIGTERM)
    # The second once the first was taken (two pending SIGTERMs would be one signal).
    await svc.systemd.wait_for(lambda: bool(svc.systemd.times("STOPPING=1")), "STOPPING=1")
    svc.proc.send_signal(signal.SIGTERM)
    assert await svc.exit_code() == 128 + signal.SIGTERM  # the exit at once, not the clean 0
    err = await svc.stderr()
    assert "second signal: exiting at once" in err
    assert "run over" not in err  # it did not wait for the run to finish
    assert not svc.socket.exists()
    # No child left: the simulated cell dies with its parent (PR_SET_PDEATHSIG), and on its
    # way out writes the fake controller's events itself.
    await until_gone(pids, "the simulated cell")
    (truth,) = (tmp_path / "runs" / "sim").glob("*.json")
    final = json.loads(truth.read_text())
    decels = [e for e in final["ur_events"] if e["kind"] == "decel_start" and e["t"] >= t_first]
    assert decels, final["ur_events"][-5:]
    # The service's stopl, not the control program's heartbeat watchdog (a stopj) nor the
    # controller's RTDE watchdog, which would have stopped an arm the service had left moving.
    assert decels[0]["detail"]["cause"] == "stopl", decels


@pytest.mark.timeout(120)
async def test_devices_down_at_start_show_as_down_and_do_not_hold_ready(
    tmp_path: Path, services: list[Service]
) -> None:
    cell = dead_cell_file(tmp_path)
    svc = await launch(
        services, tmp_path, ["-m", "sdi_hw.cli.main", "service", "--config", str(cell)]
    )
    ((_, ready),) = [(t, m) for t, m in svc.systemd.messages if "READY=1" in m]
    assert "cell down" in ready and "arm DOWN" in ready and "camera DOWN" in ready, ready
    status = await status_json(svc)
    devices = {d["name"]: d for d in status["cell"]["devices"]}
    assert sorted(devices) == ["arm", "camera", "ft300", "gripper"]
    assert not any(d["connected"] for d in devices.values())
    assert all(d["detail"] for d in devices.values()), devices  # each says why
    rc, _, err = await sdi(svc, "start", "--json")
    assert rc == 1 and "start refused: arm is down (" in err and "gripper is down (" in err
    assert "The service tries again every 5 s" in err
    svc.proc.send_signal(signal.SIGTERM)
    assert await svc.exit_code() == 0
