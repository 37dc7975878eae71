"""The Robotiq drivers and fakes meet only on pseudo-terminals: neither imports the other,
and the fakes' wire code does not come from pymodbus (so it checks the driver's pymodbus)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _imports(folder: Path) -> set[tuple[str, str]]:
    found = set()
    for path in folder.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                found |= {(path.name, a.name) for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module:
                found.add((path.name, node.module))
    return found


@pytest.mark.parametrize(
    ("folder", "forbidden"),
    [
        ("drivers/robotiq", ("fakes", "executive")),
        ("fakes/robotiq", ("drivers", "executive", "pymodbus")),
    ],
)
def test_no_import_across_the_wire(folder: str, forbidden: tuple[str, ...]) -> None:
    mods = _imports(ROOT / folder)
    assert mods, f"nothing found in {folder}"
    bad = {(f, m) for f, m in mods if m.split(".")[0] in forbidden}
    assert not bad, f"{folder} imports {sorted(bad)}"
