"""The wheel as a user installs it: exactly one top-level import package, with its data files
and the ``py.typed`` marker; ``sdi probe`` takes the device names of ``sdi fake``."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from sdi_hw.cli.main import main

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_the_wheel_installs_one_top_level_package(tmp_path: Path) -> None:
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path), str(ROOT)],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("sdi_hw-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names if ".dist-info/" not in n}
    assert tops == {"sdi_hw"}
    for data in (
        "sdi_hw/py.typed",
        "sdi_hw/config/scenarios.toml",
        "sdi_hw/drivers/ur/control.script",
        "sdi_hw/drivers/ur/rtde/__init__.py",
        "sdi_hw/executive/machine.py",
        "sdi_hw/fakes/ur/urscript/grammar.lark",
        "sdi_hw/fakes/world/contact.toml",
        "sdi_hw/calibration/__init__.py",
    ):
        assert data in names, data


@pytest.mark.parametrize(
    ("given", "device"),
    [("ft300", "ft300"), ("ft", "ft300"), ("webcam", "webcam"), ("camera", "webcam")],
)
def test_probe_takes_the_fake_device_names_and_the_old_ones(
    given: str, device: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["probe", given, "--help"])
    assert exc.value.code == 0
    assert f"usage: sdi probe {device} " in capsys.readouterr().out


def test_probe_refuses_an_unknown_device(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["probe", "lidar"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'lidar'" in err and "ft300" in err and "webcam" in err
