"""``deploy/cell.example.toml`` names every key of the cell file (walked from the msgspec structs,
so a new key without its line fails here), loads with ``load_cell_config``, shows the defaults,
and its commented-out keys (``#key = value``) load too once uncommented: the optional ones
with values of their type, the ``[executive]`` ones with the executive's own values."""

from __future__ import annotations

import re
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import msgspec
import pytest

from sdi_hw.config.cell import CellConfig, load_cell_config
from sdi_hw.executive.options import run_options

EXAMPLE = Path(__file__).resolve().parents[1] / "deploy" / "cell.example.toml"
#: ``#key = value``: a key left out on purpose (prose comments have a space after the ``#``).
COMMENTED_KEY = re.compile(r"^#(?=[a-z_]+ = )", re.M)
#: Keys whose example value is the cell's own, not the default.
NOT_DEFAULT = {("ur", "host")}


def key_paths(
    info: msgspec.inspect.Type, prefix: tuple[str, ...] = ()
) -> Iterator[tuple[str, ...]]:
    """Every key of a struct, nested tables walked (a ``Struct | None`` as the struct)."""
    for struct in _structs(info):
        for f in struct.fields:
            sub = (*prefix, f.encode_name)
            if any(True for _ in _structs(f.type)):
                yield from key_paths(f.type, sub)
            else:
                yield sub


def _structs(info: msgspec.inspect.Type) -> Iterator[msgspec.inspect.StructType]:
    """The struct a type is (or the first a union holds)."""
    if isinstance(info, msgspec.inspect.StructType):
        yield info
    elif isinstance(info, msgspec.inspect.UnionType):
        yield from [t for t in info.types if isinstance(t, msgspec.inspect.StructType)][:1]


def _lookup(data: dict[str, Any], path: tuple[str, ...]) -> Any:
    cur: Any = data
    for part in path:
        assert isinstance(cur, dict) and part in cur, f"{'.'.join(path)} missing from the example"
        cur = cur[part]
    return cur


def uncommented() -> str:
    return COMMENTED_KEY.sub("", EXAMPLE.read_text())


ALL_KEYS = sorted(key_paths(msgspec.inspect.type_info(CellConfig)))


def test_the_walk_finds_nested_and_optional_tables() -> None:
    assert ("ur", "limits", "workspace", "z") in ALL_KEYS
    assert ("camera", "intrinsics", "dist") in ALL_KEYS
    assert ("camera", "hole_tag", "face_normal_in_base") in ALL_KEYS
    assert ("executive", "expedited", "accel_factor") in ALL_KEYS
    assert ("log_level",) in ALL_KEYS and ("ur", "limits") not in ALL_KEYS


@pytest.mark.parametrize("path", ALL_KEYS, ids=".".join)
def test_every_key_has_its_line(path: tuple[str, ...]) -> None:
    _lookup(tomllib.loads(uncommented()), path)


def test_it_loads_as_it_is_and_shows_the_defaults() -> None:
    cfg = load_cell_config(EXAMPLE)
    plain = msgspec.to_builtins(cfg)
    default = msgspec.to_builtins(CellConfig())
    for path in ALL_KEYS:
        if path in NOT_DEFAULT or path[0] == "executive":
            continue
        try:
            shown = _lookup(plain, path)
        except AssertionError:
            continue  # an optional key left out (None): checked uncommented below
        assert shown == _lookup(default, path), ".".join(path)
    assert run_options(cfg.executive) == run_options()  # every [executive] key left out


def test_uncommented_it_loads_and_the_executive_keys_are_the_executives_own(
    tmp_path: Path,
) -> None:
    text = uncommented()
    assert "#" not in "".join(re.findall(r"^[^#\n]*", text, re.M))  # only prose comments left
    path = tmp_path / "cell.toml"
    path.write_text(text)
    cfg = load_cell_config(path)
    assert cfg.log_level == "INFO" and cfg.camera.focus is not None
    assert cfg.camera.part_tag.face_normal_in_base == (0.0, 0.0, 1.0)
    table = cfg.executive
    assert all(getattr(table, f) is not None for f in table.__struct_fields__)
    assert table.expedited is not None
    assert all(getattr(table.expedited, f) is not None for f in table.expedited.__struct_fields__)
    # Every value shown is the one the executive uses when the key is left out.
    assert run_options(table) == run_options()
