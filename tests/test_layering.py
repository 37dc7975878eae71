"""The layers of docs/architecture.md, checked on every import of the source — module-level,
function-local and ``TYPE_CHECKING`` ones — by dotted prefix of the installed name (one import
name, ``sdi_hw``), and no import cycle in any package. Both checks are tried on bad sources
they must catch."""

from __future__ import annotations

import ast
from collections.abc import Iterable, Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Folder at the repository root → installed package (setup.py's package_dir).
FOLDERS = {
    "sdi_hw": "sdi_hw",
    "drivers": "sdi_hw.drivers",
    "executive": "sdi_hw.executive",
    "calibration": "sdi_hw.calibration",
    "fakes": "sdi_hw.fakes",
}
LAYERS = (
    "sdi_hw.drivers",
    "sdi_hw.executive",
    "sdi_hw.calibration",
    "sdi_hw.fakes",
    "sdi_hw.service",
    "sdi_hw.cli",
)
#: What each layer must not import (by dotted prefix). The core is everything in sdi_hw that is
#: not a layer: geometry, config, errors, output, mechanics, planner, record, report, plots.
BANNED: dict[str, tuple[str, ...]] = {
    "core": LAYERS,
    "sdi_hw.drivers": (
        "sdi_hw.fakes",
        "sdi_hw.executive",
        "sdi_hw.calibration",
        "sdi_hw.service",
        "sdi_hw.cli",
    ),
    "sdi_hw.fakes": (
        "sdi_hw.drivers",
        "sdi_hw.executive",
        "sdi_hw.calibration",
        "sdi_hw.service",
        "sdi_hw.cli",
    ),
    "sdi_hw.executive": ("sdi_hw.fakes", "sdi_hw.calibration", "sdi_hw.service", "sdi_hw.cli"),
    "sdi_hw.calibration": ("sdi_hw.fakes", "sdi_hw.service", "sdi_hw.cli"),
    #: The service: top of the stack beside the CLI; it may run the simulated cell (fakes).
    "sdi_hw.service": ("sdi_hw.cli",),
    "sdi_hw.cli": (),
}
#: Names that were top-level packages before the one import name: importing them is a mistake.
OLD_ROOTS = ("drivers", "executive", "calibration", "fakes")
#: The Robotiq fakes write their own Modbus frames, so they check the driver's pymodbus.
EXTRA_BANNED = {"sdi_hw.fakes.robotiq": ("pymodbus",)}


def module_name(path: Path, root: Path = ROOT) -> str:
    """The installed dotted name of a source file: ``drivers/ur/arm.py`` is
    ``sdi_hw.drivers.ur.arm``."""
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    parts[0] = FOLDERS[parts[0]]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(source: str, module: str, is_package: bool) -> Iterator[tuple[int, str]]:
    """Every module a source imports, as (line, absolute dotted name), wherever the import
    stands; ``from a import b`` yields ``a.b`` (a module or a name in ``a``: both start with
    ``a``, which is what the prefix rules need)."""
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for alias in node.names:
                yield node.lineno, target if alias.name == "*" else f"{target}.{alias.name}"


def layer_of(module: str) -> str:
    for layer in LAYERS:
        if module == layer or module.startswith(layer + "."):
            return layer
    return "core"


def _under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def violations(source: str, module: str, is_package: bool = False) -> list[str]:
    """The layering rules broken by one source file, each as ``module:line imports name``."""
    banned = BANNED[layer_of(module)]
    extra = [b for pkg, bs in EXTRA_BANNED.items() if _under(module, pkg) for b in bs]
    out = []
    for line, name in imports_of(source, module, is_package):
        bad = any(_under(name, b) for b in (*banned, *extra, *OLD_ROOTS))
        if bad:
            out.append(f"{module}:{line} imports {name}")
    return out


def source_files(root: Path = ROOT) -> list[Path]:
    return sorted(p for folder in FOLDERS for p in (root / folder).rglob("*.py"))


def import_graph(files: Iterable[Path], root: Path = ROOT) -> dict[str, set[str]]:
    """Module → the project modules it imports (a ``from a import b`` names module ``a.b`` if
    there is one, else ``a``)."""
    mods = {module_name(p, root): p for p in files}
    graph: dict[str, set[str]] = {}
    for mod, path in mods.items():
        edges = set()
        for _, name in imports_of(path.read_text(), mod, path.name == "__init__.py"):
            target = name if name in mods else name.rpartition(".")[0]
            if target in mods and target != mod:
                edges.add(target)
        graph[mod] = edges
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                comp = []
                while True:
                    m = stack.pop()
                    on_stack.discard(m)
                    comp.append(m)
                    if m == node:
                        break
                if len(comp) > 1:
                    found.append(sorted(comp))
    return found


# --- the project ----------------------------------------------------------------------------


def test_every_import_keeps_to_its_layer() -> None:
    files = source_files()
    assert len(files) > 100
    bad = [
        v for f in files for v in violations(f.read_text(), module_name(f), f.name == "__init__.py")
    ]
    assert not bad, "\n".join(bad)


def test_no_import_cycle_in_any_package() -> None:
    found = cycles(import_graph(source_files()))
    assert not found, "modules importing each other in a cycle: " + "; ".join(
        ", ".join(c) for c in found
    )


# --- the checks catch what they must ----------------------------------------------------------

BAD_DRIVER = """
from __future__ import annotations
from typing import TYPE_CHECKING
import numpy as np
from sdi_hw.geometry import se3
from ..errors import URError
if TYPE_CHECKING:
    from sdi_hw.fakes.ur.controller import FakeURController
def f():
    from sdi_hw.cli.output import emit_json
    import sdi_hw.executive.machine
    from .. import robotiq
    from ...fakes import world
    import drivers.ur
"""


def test_layering_check_catches_every_kind_of_bad_import() -> None:
    found = violations(BAD_DRIVER, "sdi_hw.drivers.ur.arm")
    assert found == [
        "sdi_hw.drivers.ur.arm:8 imports sdi_hw.fakes.ur.controller.FakeURController",
        "sdi_hw.drivers.ur.arm:10 imports sdi_hw.cli.output.emit_json",
        "sdi_hw.drivers.ur.arm:11 imports sdi_hw.executive.machine",
        "sdi_hw.drivers.ur.arm:13 imports sdi_hw.fakes.world",
        "sdi_hw.drivers.ur.arm:14 imports drivers.ur",
    ]


@pytest.mark.parametrize(
    ("module", "source", "bad"),
    [
        ("sdi_hw.geometry", "from sdi_hw.drivers.ur import arm", True),
        ("sdi_hw.config.cell", "from ..cli import main", True),
        ("sdi_hw.config.cell", "from ..errors import ConfigError", False),
        ("sdi_hw.fakes.ur.cli", "from sdi_hw.output import emit_json", False),
        ("sdi_hw.fakes.ur.cli", "import sdi_hw.drivers", True),
        ("sdi_hw.fakes.robotiq.rtu_slave", "from pymodbus import FramerType", True),
        ("sdi_hw.executive.cell", "from sdi_hw.drivers.ur.arm import Arm", False),
        ("sdi_hw.executive.cell", "from sdi_hw.fakes.cell_process import SimChild", True),
        ("sdi_hw.calibration.ft", "from sdi_hw.executive.cell import connect_cell", False),
        ("sdi_hw.cli.run", "from sdi_hw.fakes.cell_process import SimChild", False),
        ("sdi_hw.service.runner", "from sdi_hw.executive.cell import connect_cell", False),
        ("sdi_hw.service.runner", "from sdi_hw.fakes.cell_process import SimChild", False),
        ("sdi_hw.service.server", "from sdi_hw.cli.control import run", True),
        ("sdi_hw.cli.control", "from sdi_hw.service.client import Client", False),
        ("sdi_hw.executive.cell", "from sdi_hw.service.lock import hold_cell", True),
        ("sdi_hw.logs", "from sdi_hw.service.notify import Notifier", True),
    ],
)
def test_layering_rule(module: str, source: str, bad: bool) -> None:
    assert bool(violations(source, module)) is bad


def test_cycle_check_catches_a_cycle_through_type_checking_and_local_imports(
    tmp_path: Path,
) -> None:
    pkg = tmp_path / "fakes" / "ur"
    pkg.mkdir(parents=True)
    (tmp_path / "fakes" / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "controller.py").write_text("from .dashboard import Dashboard\n")
    (pkg / "dashboard.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .safety import S\n"
    )
    (pkg / "safety.py").write_text("def f():\n    from sdi_hw.fakes.ur import controller\n")
    (pkg / "kinematics.py").write_text("from . import safety\n")
    graph = import_graph(sorted(tmp_path.rglob("*.py")), tmp_path)
    assert graph["sdi_hw.fakes.ur.safety"] == {"sdi_hw.fakes.ur.controller"}
    assert cycles(graph) == [
        ["sdi_hw.fakes.ur.controller", "sdi_hw.fakes.ur.dashboard", "sdi_hw.fakes.ur.safety"]
    ]
    (pkg / "safety.py").write_text("")
    assert cycles(import_graph(sorted(tmp_path.rglob("*.py")), tmp_path)) == []
