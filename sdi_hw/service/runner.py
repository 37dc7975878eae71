"""What the service needs from the cell (``CellRunner``), and the hook that builds one.

The service process (``daemon``) owns the socket, the lock and systemd; everything that moves
is behind a ``CellRunner``, built by a ``RunnerFactory``: an async context manager that
connects (or tries) every device on entry — a device that is down shows as down in
``status``, it does not fail the entry — and closes them on exit. ``sdi service`` uses
``sdi_hw.service.cell_runner.cell_runner_factory`` (the runner over the real drivers); tests
pass a double.

The contract, which the server relies on:

- ``status()`` is cheap and synchronous (called for every ``status`` request and watcher).
- ``start`` / ``retry`` return once the run is accepted, with its id; from then on
  ``status().run`` shows that run in a state that is not an ending (``RUN_ENDINGS``), so a
  client waiting for the end cannot mistake the previous ending for it. ``retry`` keeps the
  run's id and raises ``attempt``.
- ``abort(reason)`` sends the stop before its first ``await`` and returns once the arm
  reports that it is stopping; the reason is logged and recorded.
- A request the cell cannot honour now raises ``Refused`` whose text says why and what to do;
  a bad scenario or override raises ``ConfigError``. Both reach the client as a refusal.
- ``updates()`` is iterated by one consumer (the server), which never blocks it: it yields
  the runner's status on every change of state and at the progress rate during a run.
- On the factory's exit a run still going is aborted and finished: the arm stopped, the
  gripper holding, the record closed with its summary; then the devices are closed.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Callable
from contextlib import AbstractAsyncContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from sdi_hw.service.errors import Refused
from sdi_hw.service.protocol import Start
from sdi_hw.service.status import CellStatus


class CellRunner(Protocol):
    """The cell as the service drives it (see the module's contract)."""

    def status(self) -> CellStatus: ...

    async def start(self, request: Start) -> str: ...

    async def abort(self, reason: str = "operator") -> None: ...

    async def retry(self) -> str: ...

    async def recover(self) -> None: ...

    def updates(self) -> AsyncIterator[CellStatus]: ...


class StartingRunner:
    """What the service serves while its runner's factory tries the devices: ``status`` says
    ``starting``, every command is refused (nothing moves before the service is ready)."""

    def __init__(self, cell: str) -> None:
        self.cell = cell

    def status(self) -> CellStatus:
        return CellStatus(state="starting", cell=self.cell)

    def _refuse(self, op: str) -> Refused:
        return Refused(f"{op} refused: the service is starting (trying every device); try again")

    async def start(self, request: Start) -> str:
        raise self._refuse("start")

    async def abort(self, reason: str = "operator") -> None:
        raise self._refuse("abort")

    async def retry(self) -> str:
        raise self._refuse("retry")

    async def recover(self) -> None:
        raise self._refuse("recover")

    async def updates(self) -> AsyncIterator[CellStatus]:
        await asyncio.Event().wait()  # nothing changes until the real runner is attached
        yield self.status()  # pragma: no cover


@dataclass(frozen=True)
class ServiceOptions:
    """What ``sdi service`` was asked to serve."""

    #: The cell file (real devices), or None with ``sim``.
    config: Path | None
    #: Serve the built-in simulated cell (started as a child process).
    sim: bool
    #: The simulated cell's first scenario (``--sim --scenario``); None: the default.
    scenario: str | None
    #: Where run records go (``paths.records_dir``).
    records_dir: Path
    #: The event loop's thread at this ``SCHED_FIFO`` priority (``--rt-priority``; with
    #: ``sim`` the simulated cell's loop too, as a real controller's); None: normal.
    rt_priority: int | None = None


#: Builds the runner for the options; entering it tries every device.
RunnerFactory = Callable[[ServiceOptions], AbstractAsyncContextManager[CellRunner]]
