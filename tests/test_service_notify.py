"""sd_notify over a datagram socket of the test: both address forms, the watchdog interval
(honouring ``WATCHDOG_PID``), a no-op without systemd, a failed send that does not raise."""

from __future__ import annotations

import os
import socket
from collections.abc import Iterator
from pathlib import Path

import pytest

from sdi_hw.service.notify import NOTIFY_VARS, Notifier

pytestmark = pytest.mark.timeout(10)


@pytest.fixture
def listener(tmp_path: Path) -> Iterator[tuple[socket.socket, str]]:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    path = str(tmp_path / "notify.sock")
    sock.bind(path)
    sock.settimeout(5)
    yield sock, path
    sock.close()


def test_each_message_is_one_datagram_of_key_value_lines(
    listener: tuple[socket.socket, str],
) -> None:
    sock, path = listener
    n = Notifier(path)
    assert n.enabled
    assert n.ready("idle; every device tried")
    assert sock.recv(4096) == b"READY=1\nSTATUS=idle; every device tried"
    assert n.status("running card:\n  tilt")
    assert sock.recv(4096) == b"STATUS=running card: tilt"  # one line for systemctl status
    assert n.watchdog()
    assert sock.recv(4096) == b"WATCHDOG=1"
    assert n.stopping()
    assert sock.recv(4096) == b"STOPPING=1"
    n.close()


def test_an_abstract_address_starts_with_an_at_sign() -> None:
    name = f"sdi-hw-test-{os.getpid()}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind("\0" + name)
    sock.settimeout(5)
    try:
        n = Notifier.from_env({"NOTIFY_SOCKET": "@" + name})
        assert n.ready()
        assert sock.recv(4096) == b"READY=1"
        n.close()
    finally:
        sock.close()


def test_without_notify_socket_every_call_is_a_no_op() -> None:
    n = Notifier.from_env({"WATCHDOG_USEC": "1000000"})
    assert not n.enabled
    assert n.watchdog_interval_s is None
    assert not n.ready() and not n.status("x") and not n.watchdog() and not n.stopping()


@pytest.mark.parametrize(
    ("env", "interval"),
    [
        ({"WATCHDOG_USEC": "10000000"}, 5.0),
        ({"WATCHDOG_USEC": "10000000", "WATCHDOG_PID": str(os.getpid())}, 5.0),
        ({"WATCHDOG_USEC": "10000000", "WATCHDOG_PID": str(os.getpid() + 1)}, None),
        ({"WATCHDOG_USEC": "0"}, None),
        ({"WATCHDOG_USEC": "soon"}, None),
        ({}, None),
    ],
)
def test_the_watchdog_interval_is_half_of_watchdog_usec_for_this_process(
    env: dict[str, str], interval: float | None
) -> None:
    n = Notifier.from_env({"NOTIFY_SOCKET": "/nonexistent", **env})
    assert n.watchdog_interval_s == interval


def test_unset_removes_the_variables_so_children_do_not_inherit_them() -> None:
    env = {"NOTIFY_SOCKET": "@x", "WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "1", "HOME": "/"}
    n = Notifier.from_env(env, unset=True)
    assert n.enabled
    assert not any(v in env for v in NOTIFY_VARS)
    assert env == {"HOME": "/"}


def test_a_failed_send_is_reported_not_raised(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    n = Notifier(str(tmp_path / "nobody-listens.sock"))
    assert n.ready() is False
    assert n.watchdog() is False
    assert len([r for r in caplog.records if "cannot notify systemd" in r.message]) == 1
    n.close()
