"""The camera driver and the webcam fake meet only over HTTP: neither imports the other."""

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
    [("drivers/camera", ("fakes", "executive")), ("fakes/webcam", ("drivers", "executive"))],
)
def test_no_import_across_the_wire(folder: str, forbidden: tuple[str, ...]) -> None:
    bad = {(f, m) for f, m in _imports(ROOT / folder) if m.split(".")[0] in forbidden}
    assert not bad, f"{folder} imports {sorted(bad)}"
