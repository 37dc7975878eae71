"""Where the socket, the locks and the records live: the order of the places, what the
service picks, what a client finds, and what it says when it finds nothing."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import pytest

from sdi_hw.service.errors import NoService, ServiceError
from sdi_hw.service.paths import (
    SYSTEM_SOURCE,
    find_socket,
    listen_path,
    lock_dirs,
    records_dir,
    socket_places,
)

pytestmark = pytest.mark.timeout(10)


def _env(tmp: Path) -> dict[str, str]:
    return {
        "SDI_SOCKET": str(tmp / "env.sock"),
        "RUNTIME_DIRECTORY": f"{tmp / 'rt'}:{tmp / 'rt2'}",
        "XDG_RUNTIME_DIR": str(tmp / "xdg"),
    }


def test_the_places_in_order(tmp_path: Path) -> None:
    system = tmp_path / "run-sdi-hw"
    places = socket_places(tmp_path / "arg.sock", _env(tmp_path), system)
    assert [(p.path, p.source) for p in places] == [
        (tmp_path / "arg.sock", "--socket"),
        (tmp_path / "env.sock", "$SDI_SOCKET"),
        (tmp_path / "rt" / "control.sock", "$RUNTIME_DIRECTORY"),  # the first of several
        (system / "control.sock", SYSTEM_SOURCE),
        (tmp_path / "xdg" / "sdi-hw" / "control.sock", "$XDG_RUNTIME_DIR"),
    ]
    assert [p.source for p in socket_places(None, {}, system)] == [SYSTEM_SOURCE]


def test_the_service_listens_at_the_first_place_that_applies(tmp_path: Path) -> None:
    system = tmp_path / "run-sdi-hw"
    env = _env(tmp_path)
    assert listen_path(tmp_path / "arg.sock", env, system) == tmp_path / "arg.sock"
    assert listen_path(None, env, system) == tmp_path / "env.sock"
    del env["SDI_SOCKET"]
    assert listen_path(None, env, system) == tmp_path / "rt" / "control.sock"
    del env["RUNTIME_DIRECTORY"]
    # The system runtime directory applies only when it exists (and may be written).
    assert listen_path(None, env, system) == tmp_path / "xdg" / "sdi-hw" / "control.sock"
    system.mkdir()
    assert listen_path(None, env, system) == system / "control.sock"


def test_the_service_says_so_when_no_place_applies(tmp_path: Path) -> None:
    with pytest.raises(ServiceError, match=r"no place for the control socket.*--socket PATH"):
        listen_path(None, {}, tmp_path / "missing")


def test_a_client_takes_the_first_socket_that_exists(tmp_path: Path) -> None:
    system = tmp_path / "run-sdi-hw"
    system.mkdir()
    env = _env(tmp_path)
    xdg = tmp_path / "xdg" / "sdi-hw" / "control.sock"
    xdg.parent.mkdir(parents=True)
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(xdg))
        assert find_socket(tmp_path / "arg.sock", env, system) == xdg
        with socket.socket(socket.AF_UNIX) as s2:
            s2.bind(str(system / "control.sock"))
            assert find_socket(tmp_path / "arg.sock", env, system) == system / "control.sock"


def test_a_client_that_finds_none_names_every_place_it_looked(tmp_path: Path) -> None:
    system = tmp_path / "run-sdi-hw"
    env = _env(tmp_path)
    with pytest.raises(NoService) as exc:
        find_socket(tmp_path / "arg.sock", env, system)
    text = str(exc.value)
    for place in socket_places(tmp_path / "arg.sock", env, system):
        assert str(place.path) in text and place.source in text
    assert "not given" not in text
    with pytest.raises(NoService) as exc:
        find_socket(None, {}, system)
    assert "not given: --socket, $SDI_SOCKET, $RUNTIME_DIRECTORY, $XDG_RUNTIME_DIR" in str(
        exc.value
    )
    assert "sdi service --sim" in str(exc.value)
    assert isinstance(exc.value, ConnectionError)


def test_lock_folders_start_with_the_runtime_directories(tmp_path: Path) -> None:
    system = tmp_path / "run-sdi-hw"
    dirs = lock_dirs(_env(tmp_path), system)
    assert dirs[:3] == [tmp_path / "rt", system, tmp_path / "xdg" / "sdi-hw"]
    assert dirs[3].name == f"sdi-hw-{os.getuid()}"


def test_records_go_to_the_state_directory_under_systemd_else_the_cell_files(
    tmp_path: Path,
) -> None:
    cell = tmp_path / "etc" / "cell.toml"
    state = {"STATE_DIRECTORY": "/var/lib/sdi-hw:/var/lib/other"}
    assert records_dir("runs", cell, state) == Path("/var/lib/sdi-hw")
    assert records_dir("runs", cell, {}) == tmp_path / "etc" / "runs"
    assert records_dir("/data/runs", cell, {}) == Path("/data/runs")
    assert records_dir(None, None, {}) == Path.cwd() / "runs"
