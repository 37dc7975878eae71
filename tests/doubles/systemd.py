"""A fake systemd for the service's tests: the notify socket's other end (``Systemd``) and
``launch``, which starts ``sdi service`` (the real one, or the scripted double) as a process
of its own with ``NOTIFY_SOCKET`` and ``WATCHDOG_USEC`` set and waits for ``READY=1`` (or its
exit); ``stop_all`` ends whatever a test left running."""

from __future__ import annotations

import asyncio
import os
import socket
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from sdi_hw.service import protocol as p
from sdi_hw.service.client import Client

TESTS = Path(__file__).resolve().parents[1]


class Systemd(asyncio.DatagramProtocol):
    """The notify socket's other end: every datagram with the time it came."""

    def __init__(self, wait_s: float = 30.0) -> None:
        self.messages: list[tuple[float, str]] = []
        self.wait_s = wait_s
        self._arrived = asyncio.Event()
        self.transport: asyncio.BaseTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr: object) -> None:
        self.messages.append((time.monotonic(), data.decode()))
        self._arrived.set()

    def times(self, msg: str, after: float = 0.0) -> list[float]:
        return [t for t, m in self.messages if msg in m.splitlines() and t >= after]

    def statuses(self) -> list[str]:
        return [line for _, m in self.messages for line in m.splitlines() if "STATUS=" in line]

    async def wait_for(self, cond: Callable[[], bool], what: str) -> None:
        try:
            async with asyncio.timeout(self.wait_s):
                while not cond():
                    self._arrived.clear()
                    await self._arrived.wait()
        except TimeoutError:
            raise AssertionError(f"no {what}; got {self.messages[-10:]}") from None


class Service:
    """One service process: its control socket, its fake systemd, its stderr (a file)."""

    def __init__(
        self,
        proc: asyncio.subprocess.Process,
        socket: Path,
        systemd: Systemd,
        log: Path,
        wait_s: float = 30.0,
    ) -> None:
        self.proc, self.socket, self.systemd, self.log = proc, socket, systemd, log
        self.wait_s = wait_s

    async def request(self, message: p.Request) -> object:
        async with await Client.connect(self.socket) as client:
            return await client.request(message)

    async def exit_code(self) -> int:
        async with asyncio.timeout(self.wait_s):
            return await self.proc.wait()

    async def stderr(self) -> str:
        """Its stderr, once it has exited."""
        await self.exit_code()
        return await asyncio.to_thread(self.log.read_text)


def service_env(tmp_path: Path, notify: str | None, watchdog_usec: int) -> dict[str, str]:
    """This test's lock folder, ``tests/`` importable, and systemd's variables with ``notify``."""
    env = {k: v for k, v in os.environ.items() if k not in ("NOTIFY_SOCKET", "SDI_SOCKET")}
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS), env.get("PYTHONPATH", "")])
    env["RUNTIME_DIRECTORY"] = str(tmp_path / "rt")  # the cell locks: this test's own
    if notify is not None:
        env["NOTIFY_SOCKET"] = notify
        env["WATCHDOG_USEC"] = str(watchdog_usec)
    return env


async def launch(
    services: list[Service],
    tmp_path: Path,
    argv: Sequence[str],
    *,
    name: str = "a",
    control: str | None = None,
    until: str = "READY=1",
    watchdog_usec: int = 100_000,
    wait_s: float = 30.0,
) -> Service:
    """``python ARGV --socket …`` with its own notify socket, added to ``services``; waits
    (``wait_s``) for a line starting with ``until`` (or its exit). ``control``: the control
    socket's name."""
    notify = str(tmp_path / f"notify-{name}.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(notify)
    loop = asyncio.get_running_loop()
    _, systemd = await loop.create_datagram_endpoint(lambda: Systemd(wait_s), sock=sock)
    path = tmp_path / f"{control or name}.sock"
    log = tmp_path / f"{name}.log"  # a file, not a pipe: a pipe nobody reads fills up
    with log.open("wb") as err:
        proc = await asyncio.create_subprocess_exec(
            *(sys.executable, *argv, "--socket", str(path)),
            env=service_env(tmp_path, notify, watchdog_usec),
            cwd=tmp_path,
            stdout=asyncio.subprocess.DEVNULL,
            stderr=err,
        )
    service = Service(proc, path, systemd, log, wait_s)
    services.append(service)  # stopped by the fixture whatever happens next

    def started() -> bool:
        return any(line.startswith(until) for _, m in systemd.messages for line in m.splitlines())

    ready = asyncio.create_task(systemd.wait_for(started, until))
    exited = asyncio.create_task(proc.wait())
    done, _ = await asyncio.wait({ready, exited}, return_when=asyncio.FIRST_COMPLETED)
    for task in (ready, exited):
        task.cancel()
    await asyncio.gather(ready, exited, return_exceptions=True)
    if ready in done:
        ready.result()  # READY=1, or the timeout's AssertionError
    return service


async def stop_all(services: list[Service]) -> None:
    """Kill whatever a test left running; close the notify sockets."""
    for s in services:
        if s.proc.returncode is None:
            s.proc.kill()
            await s.proc.wait()
        if s.systemd.transport is not None:
            s.systemd.transport.close()
