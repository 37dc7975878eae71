"""Layering: the executive never imports the fakes; the run record and the report (in
``sdi_hw``) import neither the executive, nor drivers, nor fakes."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def imported_roots(path: Path) -> set[str]:
    roots: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            roots |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            roots.add(node.module.split(".")[0])
    return roots


@pytest.mark.parametrize(
    "files, banned",
    [
        (sorted((ROOT / "executive").glob("*.py")), {"fakes", "tests"}),
        (
            [*sorted((ROOT / "sdi_hw" / "record").glob("*.py")), ROOT / "sdi_hw" / "report.py"],
            {"fakes", "drivers", "executive", "tests"},
        ),
    ],
)
def test_layering(files, banned):
    assert files
    for f in files:
        bad = imported_roots(f) & banned
        assert not bad, f"{f.relative_to(ROOT)} imports {sorted(bad)}"
