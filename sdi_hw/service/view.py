"""The status as people read it: one line (systemd's ``STATUS=``), a table (``sdi status``),
and the live progress line of a run (``--watch``, ``--wait``)."""

from __future__ import annotations

import math

from sdi_hw.service.status import DeviceHealth, RunInfo, Status


def _num(value: float | None, fmt: str = "5.1f") -> str:
    return "-" if value is None else format(value, fmt)


def _duration(seconds: float) -> str:
    s = int(seconds)
    if s < 60:
        return f"{seconds:.1f} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


def force_n(run: RunInfo) -> float | None:
    """|F| of the run's newest wrench."""
    if not run.wrench or len(run.wrench) < 3:
        return None
    return math.sqrt(sum(f * f for f in run.wrench[:3]))


def progress_line(run: RunInfo) -> str:
    """``id scenario state θ ψ |F| elapsed`` in one line."""
    return (
        f"{run.id} {run.scenario}  {run.state:<12} θ {_num(run.theta_deg)}°  "
        f"ψ {_num(run.psi_deg)}°  |F| {_num(force_n(run), '6.1f')} N  {run.elapsed_s:6.1f} s"
    )


def outcome(run: RunInfo) -> str:
    """How a run ended, in words."""
    if run.state == "done":
        return f"{run.id}: done ({run.scenario}, {run.elapsed_s:.1f} s)"
    text = f"{run.id}: {run.state}"
    if run.stopped_in:
        text += f" in {run.stopped_in}"
    if run.reason:
        text += f": {run.reason}"
    if run.arm:
        text += f" (arm {run.arm})"
    return text


def _device_word(d: DeviceHealth) -> str:
    return f"{d.name} {'up' if d.connected else 'DOWN'}"


def one_line(status: Status) -> str:
    """Service state, cell state, the run, each link, for ``systemctl status``."""
    cell = status.cell
    parts = [status.service.state, f"cell {cell.state}"]
    if cell.run is not None:
        run = cell.run
        parts.append(f"run {run.id} ({run.scenario}) {run.state}")
    if cell.devices:
        parts.append(", ".join(_device_word(d) for d in cell.devices))
    return " · ".join(parts)


def _rows(header: list[str], rows: list[list[str]], indent: str = "  ") -> list[str]:
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    fmt = [indent + "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    head = indent + "  ".join(c.ljust(w) for c, w in zip(header, widths, strict=True))
    return [head.rstrip(), *(line.rstrip() for line in fmt)]


def table(status: Status) -> str:
    """``sdi status`` without ``--json``."""
    svc, cell = status.service, status.cell
    out = [
        f"service  {svc.state} (pid {svc.pid}, sdi-hw {svc.version}, protocol {svc.protocol}, "
        f"up {_duration(svc.uptime_s)}, {svc.clients} client(s), {svc.watchers} watching)",
        f"socket   {svc.socket}",
        f"cell     {cell.state}" + (f"  {cell.cell}" if cell.cell else ""),
        f"records  {svc.records_dir or '-'}",
    ]
    run = cell.run
    if run is None:
        out.append("run      none yet")
    else:
        w = run.wrench
        wrench = "-" if not w else "F (" + ", ".join(f"{x:.1f}" for x in w[:3]) + ") N"
        if w and len(w) >= 6:
            wrench += "  T (" + ", ".join(f"{x:.2f}" for x in w[3:6]) + ") N·m"
        out.append(f"run      {run.id}  {run.scenario}  {run.state} (attempt {run.attempt})")
        out.append(
            f"         θ {_num(run.theta_deg, '.1f')}°  ψ {_num(run.psi_deg, '.1f')}°  {wrench}  "
            f"elapsed {run.elapsed_s:.1f} s" + (f"  arm {run.arm}" if run.arm else "")
        )
        if run.ended and run.state != "done":
            out.append(f"         {outcome(run)}")
    if cell.devices:
        out.append("devices")
        out += _rows(
            ["name", "connected", "newest sample", "reconnects", "detail"],
            [
                [
                    d.name,
                    "yes" if d.connected else "NO",
                    "-" if d.sample_age_s is None else f"{d.sample_age_s:.3f} s ago",
                    str(d.reconnects),
                    d.detail,
                ]
                for d in cell.devices
            ],
        )
    if cell.last_runs:
        out.append("last runs")
        out += _rows(
            ["run", "scenario", "ended", "elapsed", "record"],
            [
                [
                    r.id,
                    r.scenario,
                    r.state + (f" in {r.stopped_in}" if r.stopped_in else ""),
                    f"{r.elapsed_s:.1f} s",
                    r.record or "-",
                ]
                for r in cell.last_runs
            ],
        )
    return "\n".join(out)
