"""The layers of docs/architecture.md, checked on the source: a driver and a fake meet only on
the wire; the executive never sees a fake; the bottom of ``sdi_hw`` sees no device code."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: The bottom layer of sdi_hw: pure, no devices (cli and the main job sit on top).
SDI_HW_BOTTOM = [
    "geometry.py",
    "planner.py",
    "plots.py",
    "report.py",
    "errors.py",
    "mechanics",
    "config",
    "record",
]


def imported_roots(path: Path) -> set[str]:
    """Top-level packages a file imports (absolute imports only)."""
    roots: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            roots |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            roots.add(node.module.split(".")[0])
    return roots


def _files(*parts: str) -> list[Path]:
    out: list[Path] = []
    for part in parts:
        p = ROOT / part
        out += [p] if p.suffix == ".py" else sorted(p.rglob("*.py"))
    return out


@pytest.mark.parametrize(
    ("files", "banned"),
    [
        (_files("drivers"), {"fakes", "executive"}),
        (_files("fakes"), {"drivers", "executive"}),
        # the Robotiq fakes write their own Modbus frames, so they check the driver's pymodbus
        (_files("fakes/robotiq"), {"pymodbus"}),
        (_files("executive"), {"fakes", "tests"}),
        (
            _files(*(f"sdi_hw/{p}" for p in SDI_HW_BOTTOM)),
            {"fakes", "drivers", "executive", "tests"},
        ),
    ],
    ids=["drivers", "fakes", "robotiq-fakes-own-modbus", "executive", "sdi_hw-bottom"],
)
def test_layering(files: list[Path], banned: set[str]) -> None:
    assert files
    for f in files:
        bad = imported_roots(f) & banned
        assert not bad, f"{f.relative_to(ROOT)} imports {sorted(bad)}"
