"""``deploy/sdi-hw.service``: ``systemd-analyze verify`` passes on a copy whose ``ExecStart``
names the installed ``sdi`` (it prints nothing: warnings are how it reports bad keys and
values), the unit has what the deployment relies on, and its ``ExecStart`` is a command line
``sdi service`` accepts. Never skipped: without systemd-analyze the test fails and says so."""

from __future__ import annotations

import argparse
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from sdi_hw.cli import service as service_cli
from sdi_hw.service.paths import APP_DIR, SYSTEM_RUNTIME_DIR

pytestmark = pytest.mark.timeout(60)

UNIT = Path(__file__).resolve().parents[1] / "deploy" / "sdi-hw.service"
INSTALLED_SDI = "/opt/sdi-hw/venv/bin/sdi"


def directives(text: str) -> dict[str, list[str]]:
    """``Section.Key`` → every value given (a key may repeat), comments and blanks left out."""
    out: dict[str, list[str]] = {}
    section = ""
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line[0] in "#;":
            continue
        if line.startswith("["):
            section = line.strip("[]")
            continue
        key, _, value = line.partition("=")
        out.setdefault(f"{section}.{key.strip()}", []).append(value.strip())
    return out


def systemd_analyze() -> str:
    tool = shutil.which("systemd-analyze")
    if tool is None:
        pytest.fail(
            "systemd-analyze is not on this machine: it checks deploy/sdi-hw.service; install "
            "systemd (Debian/Ubuntu: `apt-get install systemd`) where the tests run"
        )
    return tool


def installed_sdi() -> Path:
    sdi = Path(sys.executable).parent / "sdi"
    if not sdi.exists():
        pytest.fail(f"no `sdi` next to {sys.executable}: install the project (`pip install -e .`)")
    return sdi


def verify(tmp_path: Path, text: str) -> subprocess.CompletedProcess[str]:
    copy = tmp_path / "sdi-hw.service"
    copy.write_text(text)
    return subprocess.run(
        [systemd_analyze(), "verify", str(copy)], capture_output=True, text=True, timeout=30
    )


def installed_copy() -> str:
    text = UNIT.read_text()
    assert f"ExecStart={INSTALLED_SDI} service " in text
    return text.replace(f"ExecStart={INSTALLED_SDI} ", f"ExecStart={installed_sdi()} ")


def test_systemd_analyze_verify_passes_on_the_unit(tmp_path: Path) -> None:
    done = verify(tmp_path, installed_copy())
    assert (done.returncode, done.stdout + done.stderr) == (0, "")


@pytest.mark.parametrize(
    ("old", "new"),
    [("Restart=on-failure", "Restart=sometimes"), ("WatchdogSec=", "WatchdogSecs=")],
)
def test_verify_does_catch_a_bad_value_or_key(tmp_path: Path, old: str, new: str) -> None:
    done = verify(tmp_path, installed_copy().replace(old, new))
    assert done.stdout + done.stderr  # so "prints nothing" above means something


def test_the_unit_has_what_the_deployment_relies_on() -> None:
    d = directives(UNIT.read_text())
    one = {k: v[-1] for k, v in d.items()}
    assert one["Service.Type"] == "notify"
    assert one["Service.NotifyAccess"] == "main"
    assert one["Service.WatchdogSec"].endswith("s")
    assert one["Service.Restart"] == "on-failure"
    assert one["Service.User"] == one["Service.Group"] == "sdi-hw"
    assert set(one["Service.SupplementaryGroups"].split()) == {"dialout", "video"}
    # The socket where a client outside the unit looks for it, the records where they stay.
    assert one["Service.RuntimeDirectory"] == APP_DIR == SYSTEM_RUNTIME_DIR.name
    assert one["Service.StateDirectory"] == APP_DIR
    assert one["Service.ProtectSystem"] == "strict"
    assert d["Service.ReadWritePaths"] == [f"/var/lib/{APP_DIR}"]  # the records only
    assert one["Service.NoNewPrivileges"] == one["Service.PrivateTmp"] == "yes"
    assert int(one["Service.LimitRTPRIO"]) > 0
    assert one["Service.KillMode"] == "mixed"  # SIGTERM to sdi only: it stops its child
    assert one["Install.WantedBy"] == "multi-user.target"


def test_execstart_is_a_command_line_sdi_service_accepts() -> None:
    argv = shlex.split(directives(UNIT.read_text())["Service.ExecStart"][0])
    assert argv[:2] == [INSTALLED_SDI, "service"]
    parser = argparse.ArgumentParser()
    service_cli.add_arguments(parser)
    args = parser.parse_args(argv[2:])
    assert args.config == f"/etc/{APP_DIR}/cell.toml" and args.group == "sdi-hw"
    assert args.socket is None  # $RUNTIME_DIRECTORY/control.sock
