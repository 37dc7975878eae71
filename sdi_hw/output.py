"""Output conventions: one JSON object on stdout for scripts, progress on stderr."""

from __future__ import annotations

import sys
from typing import Any

import msgspec
import numpy as np


def _enc_hook(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise NotImplementedError(f"cannot encode {type(obj).__name__} as JSON")


def to_json(obj: Any) -> str:
    """One line of JSON (numpy values converted)."""
    return msgspec.json.encode(obj, enc_hook=_enc_hook).decode()


def emit_json(obj: Any) -> None:
    """Print ``obj`` as one JSON line on stdout and flush (readers may be waiting on it)."""
    sys.stdout.write(to_json(obj) + "\n")
    sys.stdout.flush()


def progress(message: str) -> None:
    """A progress line on stderr."""
    print(message, file=sys.stderr, flush=True)
