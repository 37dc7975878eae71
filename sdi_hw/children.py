"""Child processes that never outlive their parent: ``PR_SET_PDEATHSIG`` before the exec.

The simulated cell and the service's report drawer are children of a process that may die
without stopping them (``kill -9``, a second signal's exit at once). Linux sends such a child
SIGTERM when its parent dies if the child asked for it, which it does between the fork and
the exec (``preexec_fn``).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal

#: Linux prctl option: deliver a signal to the child when its parent dies.
_PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:  # pragma: no cover - runs in the child before exec
    """SIGTERM this (child) process when its parent dies (no orphans)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


def die_with_parent_niced(increment: int) -> None:  # pragma: no cover - in the child
    """As :func:`die_with_parent`, and lower the child's CPU priority by ``increment``."""
    die_with_parent()
    with contextlib.suppress(OSError):
        os.nice(increment)
