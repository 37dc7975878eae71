"""Where the control socket, the cell lock and the run records live.

The control socket is the first of: ``--socket PATH``, ``$SDI_SOCKET``,
``$RUNTIME_DIRECTORY/control.sock`` (systemd's ``RuntimeDirectory=``), ``/run/sdi-hw/control.sock``
(the unit's runtime directory, seen from outside the unit), ``$XDG_RUNTIME_DIR/sdi-hw/control.sock``
(a service run by hand). The service listens at the first that applies; a client talks to the
first that exists and, finding none, names every place it looked.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from sdi_hw.service.errors import NoService, ServiceError

SOCKET_NAME = "control.sock"
APP_DIR = "sdi-hw"
#: The unit's ``RuntimeDirectory=sdi-hw``.
SYSTEM_RUNTIME_DIR = Path("/run") / APP_DIR
#: How the system runtime directory is named in messages (it is a candidate, not a variable).
SYSTEM_SOURCE = "the unit's RuntimeDirectory"


@dataclass(frozen=True)
class Place:
    """One candidate for the control socket, and where the candidate came from."""

    path: Path
    source: str

    def __str__(self) -> str:
        return f"{self.path} ({self.source})"


def _env(env: Mapping[str, str] | None) -> Mapping[str, str]:
    return os.environ if env is None else env


def _first_dir(value: str | None) -> Path | None:
    """systemd joins several ``RuntimeDirectory=``/``StateDirectory=`` entries with ``:``."""
    if not value:
        return None
    first = value.split(":")[0]
    return Path(first) if first else None


def socket_places(
    explicit: str | os.PathLike[str] | None = None,
    env: Mapping[str, str] | None = None,
    system_dir: Path = SYSTEM_RUNTIME_DIR,
) -> list[Place]:
    """Every candidate for the socket, in order (those whose variable is unset left out)."""
    env = _env(env)
    places = []
    if explicit:
        places.append(Place(Path(explicit), "--socket"))
    if env.get("SDI_SOCKET"):
        places.append(Place(Path(env["SDI_SOCKET"]), "$SDI_SOCKET"))
    runtime = _first_dir(env.get("RUNTIME_DIRECTORY"))
    if runtime is not None:
        places.append(Place(runtime / SOCKET_NAME, "$RUNTIME_DIRECTORY"))
    places.append(Place(system_dir / SOCKET_NAME, SYSTEM_SOURCE))
    if env.get("XDG_RUNTIME_DIR"):
        xdg = Path(env["XDG_RUNTIME_DIR"]) / APP_DIR / SOCKET_NAME
        places.append(Place(xdg, "$XDG_RUNTIME_DIR"))
    return places


def _writable_dir(path: Path) -> bool:
    return path.is_dir() and os.access(path, os.W_OK | os.X_OK)


def listen_path(
    explicit: str | os.PathLike[str] | None = None,
    env: Mapping[str, str] | None = None,
    system_dir: Path = SYSTEM_RUNTIME_DIR,
) -> Path:
    """Where the service listens: the first place that applies (a path given, a variable set,
    the system runtime directory if it exists and this process may write there)."""
    places = socket_places(explicit, env, system_dir)
    for place in places:
        if place.source != SYSTEM_SOURCE or _writable_dir(system_dir):
            return place.path
    raise ServiceError(
        "no place for the control socket: none of --socket, $SDI_SOCKET, $RUNTIME_DIRECTORY, "
        f"$XDG_RUNTIME_DIR is set and {system_dir} is not a folder this user may write; "
        "pass --socket PATH"
    )


def find_socket(
    explicit: str | os.PathLike[str] | None = None,
    env: Mapping[str, str] | None = None,
    system_dir: Path = SYSTEM_RUNTIME_DIR,
) -> Path:
    """Where a client connects: the first candidate that exists (or that this user may not
    even look at: connecting then says so). ``NoService`` names every place looked at."""
    places = socket_places(explicit, env, system_dir)
    for place in places:
        try:
            place.path.stat()
        except PermissionError:
            return place.path
        except OSError:
            continue
        return place.path
    unset = [
        name
        for name, given in (
            ("--socket", bool(explicit)),
            ("$SDI_SOCKET", bool(_env(env).get("SDI_SOCKET"))),
            ("$RUNTIME_DIRECTORY", bool(_env(env).get("RUNTIME_DIRECTORY"))),
            ("$XDG_RUNTIME_DIR", bool(_env(env).get("XDG_RUNTIME_DIR"))),
        )
        if not given
    ]
    looked = "; ".join(str(p) for p in places)
    raise NoService(
        f"no sdi service found: no control socket at {looked}"
        + (f" (not given: {', '.join(unset)})" if unset else "")
        + ". Start one (`sdi service --sim`, or `systemctl start sdi-hw`) or pass --socket PATH."
    )


def lock_dirs(
    env: Mapping[str, str] | None = None, system_dir: Path = SYSTEM_RUNTIME_DIR
) -> list[Path]:
    """Where cell locks may live, in order, shared by ``sdi service`` and ``sdi run --config``:
    ``$RUNTIME_DIRECTORY``, the system runtime directory, ``$XDG_RUNTIME_DIR/sdi-hw``, a
    per-user folder in the temporary directory. A lock is taken in the first this user may
    write, after checking that no other holds the same cell in any of them."""
    env = _env(env)
    dirs = []
    runtime = _first_dir(env.get("RUNTIME_DIRECTORY"))
    if runtime is not None:
        dirs.append(runtime)
    dirs.append(system_dir)
    if env.get("XDG_RUNTIME_DIR"):
        dirs.append(Path(env["XDG_RUNTIME_DIR"]) / APP_DIR)
    dirs.append(Path(tempfile.gettempdir()) / f"{APP_DIR}-{os.getuid()}")
    return list(dict.fromkeys(dirs))


def records_dir(
    cell_records_dir: str | None,
    cell_file: str | os.PathLike[str] | None,
    env: Mapping[str, str] | None = None,
) -> Path:
    """Where run records go: ``$STATE_DIRECTORY`` under systemd (``StateDirectory=``), else the
    cell file's ``records_dir`` (relative to the cell file's folder), else ``./runs``; always
    an absolute path (it is shown in ``sdi status`` and in run records' paths)."""
    state = _first_dir(_env(env).get("STATE_DIRECTORY"))
    if state is not None:
        return state
    rel = Path(cell_records_dir or "runs")
    if rel.is_absolute():
        return rel
    base = Path.cwd() if cell_file is None else Path(cell_file).resolve().parent
    return base / rel
