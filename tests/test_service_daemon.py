"""The service process (``sdi service`` with the scripted runner double behind it) under a
test playing systemd: ``NOTIFY_SOCKET`` is a datagram socket of the test. READY once the
socket listens (a device down does not hold it back), WATCHDOG pings that stop while the loop
is stalled, STATUS on changes, STOPPING and exit 0 on SIGTERM with the run aborted first and its
record written, a second signal exits at once, and a second service on the cell is refused."""

from __future__ import annotations

import itertools
import json
import signal
import time
from collections.abc import AsyncIterator
from pathlib import Path

import pytest
from doubles.service_runner import STALL_S
from doubles.systemd import Service, launch, stop_all

from sdi_hw.service import protocol as p
from sdi_hw.service.errors import ErrorReply

pytestmark = pytest.mark.timeout(90)

WAIT_S = 30.0
#: WATCHDOG_USEC given to the service: a ping every 50 ms.
WATCHDOG_USEC = 100_000


async def start_service(
    services: list[Service],
    tmp_path: Path,
    *argv: str,
    name: str = "a",
    control: str | None = None,
    until: str = "READY=1",
) -> Service:
    """``sdi service`` (scripted double) under a fake systemd (``doubles.systemd.launch``)."""
    return await launch(
        services,
        tmp_path,
        ["-m", "doubles.service_runner", *argv],
        name=name,
        control=control,
        until=until,
        watchdog_usec=WATCHDOG_USEC,
        wait_s=WAIT_S,
    )


@pytest.fixture
async def services() -> AsyncIterator[list[Service]]:
    started: list[Service] = []
    yield started
    await stop_all(started)


async def test_ready_watchdog_status_then_sigterm_aborts_the_run_and_exits_0(
    tmp_path: Path, services: list[Service]
) -> None:
    svc = await start_service(services, tmp_path, "--sim", "--scenario", "down:ft300")
    systemd = svc.systemd
    ((t_ready, ready),) = [(t, m) for t, m in systemd.messages if "READY=1" in m]
    # READY only once the socket listens; the device that is down does not hold it back.
    assert svc.socket.stat().st_mode & 0o777 == 0o660
    assert "ft300 DOWN" in ready and "arm up" in ready
    await systemd.wait_for(lambda: len(systemd.times("WATCHDOG=1", t_ready)) >= 3, "pings")
    run = await svc.request(p.Start(scenario="hold"))
    assert run == {"run_id": "r1", "run": pytest.approx(run["run"])}  # type: ignore[index]
    await systemd.wait_for(
        lambda: any("run r1 (hold) tilt" in s for s in systemd.statuses()), "STATUS= in tilt"
    )
    statuses = systemd.statuses()
    assert all(a != b for a, b in itertools.pairwise(statuses))  # changes only
    svc.proc.send_signal(signal.SIGTERM)
    assert await svc.exit_code() == 0
    assert systemd.times("STOPPING=1")
    err = await svc.stderr()
    # One line per event, with the device and its state; the stop went out on the signal,
    # before the signal's own log line (and STOPPING=1): nothing goes before the stop.
    assert "link device=ft300 state=down detail='not found'" in err
    assert err.index("stop sent run=r1 state=tilt") < err.index("signal: stopping")
    summary = json.loads((tmp_path / "runs" / "r1-hold.json").read_text())["summary"]
    assert summary == {"state": "aborted", "stopped_in": "tilt", "attempts": 1}
    assert not svc.socket.exists()


async def test_a_stalled_loop_stops_the_watchdog_pings(
    tmp_path: Path, services: list[Service]
) -> None:
    svc = await start_service(services, tmp_path, "--sim")
    systemd = svc.systemd
    await systemd.wait_for(lambda: len(systemd.times("WATCHDOG=1")) >= 3, "pings")
    t_sent = time.monotonic()
    await svc.request(p.Start(scenario="stall"))  # blocks the service's loop for STALL_S
    t_back = time.monotonic()
    assert t_back - t_sent >= STALL_S
    await systemd.wait_for(lambda: len(systemd.times("WATCHDOG=1", t_back)) >= 3, "pings again")
    pings = systemd.times("WATCHDOG=1", t_sent - 0.5)
    gaps = [b - a for a, b in itertools.pairwise(pings)]
    assert max(gaps) >= 0.8 * STALL_S, gaps  # nothing while the loop was stuck
    assert sorted(gaps)[len(gaps) // 2] < 0.5 * STALL_S  # and every ~50 ms otherwise
    svc.proc.send_signal(signal.SIGINT)
    assert await svc.exit_code() == 0


async def test_a_second_signal_exits_at_once_after_the_stop_was_sent(
    tmp_path: Path, services: list[Service]
) -> None:
    svc = await start_service(services, tmp_path, "--sim")
    await svc.request(p.Start(scenario="slow-stop"))
    svc.proc.send_signal(signal.SIGTERM)  # the abort hangs after sending the stop
    await svc.systemd.wait_for(lambda: bool(svc.systemd.times("STOPPING=1")), "STOPPING=1")
    t0 = time.monotonic()
    svc.proc.send_signal(signal.SIGTERM)
    assert await svc.exit_code() == 128 + signal.SIGTERM
    assert time.monotonic() - t0 < 10.0  # not the abort's 30 s
    err = await svc.stderr()
    assert err.index("stop sent") < err.index("second signal: exiting at once")
    assert not svc.socket.exists()


async def test_a_second_service_on_the_same_cell_is_refused_with_the_holders_pid(
    tmp_path: Path, services: list[Service]
) -> None:
    cell = tmp_path / "cell.toml"
    cell.write_text('records_dir = "records"\n')
    (tmp_path / "alias.toml").symlink_to(cell)
    first = await start_service(services, tmp_path, "--config", str(cell))
    status = await first.request(p.StatusRequest())
    assert status["service"]["records_dir"] == str(tmp_path / "records")  # type: ignore[index]
    second = await start_service(
        services, tmp_path, "--config", str(tmp_path / "alias.toml"), name="b"
    )
    assert await second.exit_code() == 1
    err = await second.stderr()
    assert f"the cell {cell} is held by pid {first.proc.pid}" in err
    assert not second.systemd.times("READY=1")
    # And a second service on the same socket is refused with that one's pid.
    third = await start_service(services, tmp_path, "--sim", name="c", control="a")
    assert await third.exit_code() == 1
    assert f"a service with pid {first.proc.pid} already listens at {first.socket}" in (
        await third.stderr()
    )
    first.proc.send_signal(signal.SIGTERM)
    assert await first.exit_code() == 0


async def test_while_starting_status_says_so_and_a_signal_stops_it_cleanly(
    tmp_path: Path, services: list[Service]
) -> None:
    svc = await start_service(
        services, tmp_path, "--sim", "--scenario", "never-ready", until="STATUS="
    )
    status = await svc.request(p.StatusRequest())
    assert status["service"]["state"] == "starting"  # type: ignore[index]
    assert status["cell"]["state"] == "starting"  # type: ignore[index]
    with pytest.raises(ErrorReply, match="start refused: the service is starting"):
        await svc.request(p.Start())
    svc.proc.send_signal(signal.SIGTERM)
    assert await svc.exit_code() == 0
    assert svc.systemd.times("STOPPING=1") and not svc.systemd.times("READY=1")
    assert "stopped during start-up" in await svc.stderr()
    assert not svc.socket.exists()
