"""Decoding TOML into structs with errors that name the key, the value and what is allowed."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any, TypeVar

import msgspec

from sdi_hw.errors import ConfigError

T = TypeVar("T")

_PATH_RE = re.compile(r"at `\$(?P<path>[^`]*)`")


def _lookup(data: Any, path: str) -> Any:
    """Follow a msgspec error path like ``.gripper.max_opening_mm`` or ``[2]`` into data."""
    cur = data
    for key, idx in re.findall(r"\.([A-Za-z0-9_]+)|\[(\d+)\]", path):
        try:
            cur = cur[key] if key else cur[int(idx)]
        except (KeyError, IndexError, TypeError):
            return None
    return cur


def convert(data: dict[str, Any], type_: type[T], *, source: str = "config") -> T:
    """Convert a plain mapping into ``type_``; raise ConfigError naming key, value and rule."""
    try:
        return msgspec.convert(data, type_, strict=True)
    except msgspec.ValidationError as exc:
        msg = str(exc)
        m = _PATH_RE.search(msg)
        if m:
            path = m.group("path").lstrip(".")
            value = _lookup(data, m.group("path"))
            rule = msg[: m.start()].rstrip(" -")
            unknown = re.search(r"unknown field `([^`]+)`", rule)
            if unknown:
                key = f"{path}.{unknown.group(1)}" if path else unknown.group(1)
                raise ConfigError(f"{source}: unknown key '{key}'") from None
            shown = "(missing)" if value is None else repr(value)
            raise ConfigError(f"{source}: key '{path}' = {shown}: {rule}") from None
        raise ConfigError(f"{source}: {msg}") from None


def decode_toml(text_or_path: str | Path, type_: type[T], *, source: str | None = None) -> T:
    """Read TOML (a path or the text itself) and validate it into ``type_``."""
    if isinstance(text_or_path, Path) or (
        isinstance(text_or_path, str)
        and "\n" not in text_or_path
        and text_or_path.endswith(".toml")
    ):
        path = Path(text_or_path)
        try:
            text = path.read_text()
        except OSError as exc:
            raise ConfigError(f"cannot read config file {path}: {exc.strerror}") from None
        source = source or str(path)
    else:
        text = str(text_or_path)
        source = source or "config"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None
    return convert(data, type_, source=source)
