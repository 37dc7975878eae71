"""The operator commands without a service (exit 3 saying where they looked, or why the
socket cannot be opened), their usage errors (exit 2), ``sdi service``'s flags and its
refusal to run without a cell runner, and the readable status."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from sdi_hw.cli.main import main
from sdi_hw.service.status import CellStatus, DeviceHealth, RunInfo, ServiceInfo, Status
from sdi_hw.service.view import one_line, progress_line, table

pytestmark = pytest.mark.timeout(30)


@pytest.fixture
def no_env(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Path:
    """No socket variables but $SDI_SOCKET, pointing at nothing in ``tmp_path``."""
    for var in ("RUNTIME_DIRECTORY", "XDG_RUNTIME_DIR"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("SDI_SOCKET", str(tmp_path / "none.sock"))
    return tmp_path / "none.sock"


@pytest.mark.parametrize("argv", [["status"], ["abort"], ["start", "--wait"], ["recover"]])
def test_without_a_service_exit_3_naming_every_place_looked(
    argv: list[str], no_env: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 3
    err = capsys.readouterr().err
    assert (
        f"sdi {argv[0]}: no sdi service found: no control socket at {no_env} ($SDI_SOCKET)" in err
    )
    assert "/run/sdi-hw/control.sock" in err and "not given: --socket" in err


def test_with_json_the_error_is_one_object_on_stdout(
    no_env: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["status", "--json"]) == 3
    obj = json.loads(capsys.readouterr().out)
    assert obj["error"] == "no-service" and str(no_env) in obj["reason"]


def test_a_socket_nobody_listens_on_is_named_as_left_over(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "stale.sock"
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(path))
    s.close()
    assert main(["abort", "--socket", str(path)]) == 3
    assert f"nothing listens at {path}: the socket is left over" in capsys.readouterr().err


@pytest.fixture
def open_dir() -> Iterator[Path]:
    """A folder every user may enter (pytest's own are the owner's only)."""
    path = Path(tempfile.mkdtemp(prefix="sdi-hw-test-"))
    path.chmod(0o755)
    yield path
    for p in path.iterdir():
        p.unlink()
    path.rmdir()


def _as_nobody(argv: list[str]) -> tuple[int, str]:
    """``main(argv)`` in a forked child that has dropped root (root opens any socket), or as
    this user when not root: its exit code and stderr."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        code = 99
        try:
            os.close(r)
            sys.stderr = os.fdopen(w, "w")
            if os.geteuid() == 0:
                os.setgroups([])
                os.setgid(65534)
                os.setuid(65534)
            code = main(argv)
        finally:
            sys.stderr.flush()
            os._exit(code)
    os.close(w)
    with os.fdopen(r) as f:
        err = f.read()
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status), err


def test_a_client_that_may_not_open_the_socket_is_told_why(open_dir: Path) -> None:
    path = open_dir / "control.sock"
    listener = socket.socket(socket.AF_UNIX)
    listener.bind(str(path))
    listener.listen()
    path.chmod(0o660 if os.geteuid() == 0 else 0o000)
    try:
        code, err = _as_nobody(["status", "--socket", str(path)])
    finally:
        listener.close()
    assert code == 3, err
    assert f"cannot open the control socket {path}: permission denied" in err
    assert "join that group" in err


@pytest.mark.parametrize(
    "argv",
    [
        ["start", "--length", "long"],
        ["status", "--wait"],
        ["service"],
        ["service", "--sim", "--config", "cell.toml"],
        ["service", "--config", "cell.toml", "--scenario", "lid"],
        ["service", "--sim", "--log-level", "loud"],
    ],
)
def test_usage_errors_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "error:" in capsys.readouterr().err


def test_sdi_service_documents_its_flags(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["service", "--help"])
    out = capsys.readouterr().out
    for flag in ("--config", "--sim", "--scenario", "--socket", "--group", "--log-level"):
        assert flag in out


def test_sdi_service_with_an_unknown_scenario_exits_1_before_the_simulated_cell(
    tmp_path: Path,
) -> None:
    sock = tmp_path / "c.sock"
    argv = ["service", "--sim", "--scenario", "nope", "--socket", str(sock)]
    done = subprocess.run(
        [sys.executable, "-m", "sdi_hw.cli.main", *argv],
        capture_output=True,
        text=True,
        timeout=30,
        cwd=tmp_path,
    )
    assert done.returncode == 1
    assert "sdi service: error:" in done.stderr and "nope" in done.stderr
    assert not sock.exists()
    assert not (tmp_path / "runs" / "sim").exists()  # no simulated cell was started


def _status() -> Status:
    run = RunInfo(
        id="r3",
        scenario="card",
        state="tilt",
        attempt=2,
        theta_deg=41.25,
        psi_deg=3.0,
        wrench=[0.5, -1.0, 12.0, 0.01, 0.02, -0.03],
        elapsed_s=12.34,
        arm="moving",
    )
    past = RunInfo(
        id="r2",
        scenario="card",
        state="aborted",
        stopped_in="regrasp",
        elapsed_s=30.0,
        record="/var/lib/sdi-hw/r2.mcap",
    )
    return Status(
        service=ServiceInfo(
            state="ready",
            pid=42,
            version="0.1.0",
            protocol=1,
            socket="/run/sdi-hw/control.sock",
            records_dir="/var/lib/sdi-hw",
            uptime_s=3725.0,
            clients=2,
            watchers=1,
        ),
        cell=CellStatus(
            state="running",
            cell="/etc/sdi-hw/cell.toml",
            run=run,
            devices=[
                DeviceHealth(name="arm", connected=True, sample_age_s=0.002),
                DeviceHealth(name="ft300", connected=False, reconnects=3, detail="no reply"),
            ],
            last_runs=[past],
        ),
    )


def test_the_readable_status_shows_the_run_the_links_and_the_last_runs() -> None:
    text = table(_status())
    assert text.splitlines()[0] == (
        "service  ready (pid 42, sdi-hw 0.1.0, protocol 1, up 1 h 02 min, 2 client(s), 1 watching)"
    )
    assert "run      r3  card  tilt (attempt 2)" in text
    assert "θ 41.2°  ψ 3.0°  F (0.5, -1.0, 12.0) N  T (0.01, 0.02, -0.03) N·m" in text
    assert "  ft300  NO         -              3           no reply" in text
    assert "  arm    yes        0.002 s ago    0" in text
    assert "  r2   card      aborted in regrasp  30.0 s   /var/lib/sdi-hw/r2.mcap" in text
    assert one_line(_status()) == ("ready · cell running · run r3 (card) tilt · arm up, ft300 DOWN")
    assert progress_line(_status().cell.run) == (  # type: ignore[arg-type]
        "r3 card  tilt         θ  41.2°  ψ   3.0°  |F|   12.1 N    12.3 s"
    )
