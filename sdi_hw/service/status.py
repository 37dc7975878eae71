"""What ``status`` reports: the service, the current run, each device's link, the last runs.

Typed ``msgspec`` structs, so the runner builds them with checked field names and a client
reads them back with ``msgspec.convert``. Unknown fields are ignored on decoding (a newer
service may add some); units are in the field names.
"""

from __future__ import annotations

import msgspec

#: The states a run ends in (``unverified``: it ran to the end but the insertion could not be
#: confirmed). ``aborted`` and ``fault`` can be retried.
RUN_ENDINGS = ("done", "aborted", "fault", "unverified")
#: The states of the service process itself.
SERVICE_STATES = ("starting", "ready", "stopping")


class RunInfo(msgspec.Struct, kw_only=True):
    """One run: the current one (live) or a past one (with its record)."""

    id: str
    scenario: str
    #: ``idle``, a phase of the procedure (``locate_part`` … ``release``), ``retry``, or an
    #: ending (``RUN_ENDINGS``).
    state: str
    #: 1 for the first try, +1 per ``retry`` of the same run.
    attempt: int = 1
    theta_deg: float | None = None
    psi_deg: float | None = None
    #: The newest wrist wrench: [fx, fy, fz] N, [tx, ty, tz] N·m, in the sensor frame.
    wrench: list[float] | None = None
    elapsed_s: float = 0.0
    #: The state an abort or a fault stopped it in.
    stopped_in: str | None = None
    #: Why it ended other than ``done`` (the abort's reason, the fault's kind and text).
    reason: str | None = None
    #: What the arm reports: ``moving``, ``stopping``, ``stopped``, ``protective stop``, …
    arm: str | None = None
    success: bool | None = None
    record: str | None = None
    report: str | None = None

    @property
    def ended(self) -> bool:
        return self.state in RUN_ENDINGS


class DeviceHealth(msgspec.Struct, kw_only=True):
    """One device's link: up or down, how fresh its data is, how often it came back."""

    name: str
    connected: bool
    #: Age of the newest sample from the device (s); None before the first.
    sample_age_s: float | None = None
    reconnects: int = 0
    #: Free text: why it is down, a mode (``protective stop``), the port or address.
    detail: str = ""


class CellStatus(msgspec.Struct, kw_only=True):
    """The runner's part of the status."""

    #: ``idle`` (nothing runs), ``running``, ``stopped`` (after an abort or a fault: retry or
    #: start), ``recovering``, ``protective stop``, ``emergency stop``, ``down`` (a device
    #: missing), …: free text the runner chooses, shown as is.
    state: str
    #: ``sim:SCENARIO`` for the simulated cell, else the cell file.
    cell: str = ""
    #: The current (or most recent) run, None before the first.
    run: RunInfo | None = None
    devices: list[DeviceHealth] = msgspec.field(default_factory=list)
    #: Finished runs, newest first, with their record paths.
    last_runs: list[RunInfo] = msgspec.field(default_factory=list)


class ServiceInfo(msgspec.Struct, kw_only=True):
    """The service process's part of the status."""

    state: str
    pid: int
    version: str
    protocol: int
    socket: str
    records_dir: str
    uptime_s: float
    clients: int = 0
    watchers: int = 0
    #: Updates a slow watcher did not get (skipped), and watchers dropped for being too slow.
    skipped_updates: int = 0
    dropped_watchers: int = 0
    #: The service's own asyncio tasks and Python threads now (``bench/soak.py`` watches
    #: them for growth from run to run).
    tasks: int = 0
    threads: int = 0


class Status(msgspec.Struct, kw_only=True):
    """The reply to ``status``, and each update of ``watch``."""

    service: ServiceInfo
    cell: CellStatus

    def find_run(self, run_id: str) -> RunInfo | None:
        """The run with this id, current or past."""
        for run in ([self.cell.run] if self.cell.run else []) + self.cell.last_runs:
            if run.id == run_id:
                return run
        return None
