"""Argument checks shared by the built-in tables: six numbers, a pose, a register address."""

from __future__ import annotations

from typing import Any

import numpy as np

from sdi_hw.fakes.ur.urscript.errors import ScriptRuntimeError
from sdi_hw.fakes.ur.urscript.values import Pose


def vec6(v: Any, what: str) -> np.ndarray:
    if not isinstance(v, list) or len(v) != 6:
        raise ScriptRuntimeError(f"{what} must be a list or pose of 6 numbers")
    try:
        out = np.array([float(x) for x in v])
    except (TypeError, ValueError):
        raise ScriptRuntimeError(f"{what} must contain numbers") from None
    if not np.all(np.isfinite(out)):
        raise ScriptRuntimeError(f"{what} must contain finite numbers")
    return out


def to_pose(v: Any) -> Pose:
    return Pose(float(x) for x in v)


def reg_index(addr: Any, n: int, what: str) -> int:
    if not isinstance(addr, int) or isinstance(addr, bool) or not 0 <= addr < n:
        raise ScriptRuntimeError(f"{what}: register address {addr!r} out of range 0..{n - 1}")
    return addr


def vec3(v: Any, what: str) -> list[float]:
    if not isinstance(v, list) or len(v) != 3:
        raise ScriptRuntimeError(f"{what} must be a list of 3 numbers")
    try:
        out = [float(x) for x in v]
    except (TypeError, ValueError):
        raise ScriptRuntimeError(f"{what} must contain numbers") from None
    if not all(np.isfinite(out)):
        raise ScriptRuntimeError(f"{what} must contain finite numbers")
    return out
