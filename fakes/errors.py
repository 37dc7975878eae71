"""The fakes' own errors (a fake's protocol errors are the wire's; these are about the fakes)."""

from __future__ import annotations

from sdi_hw.errors import SdiError


class SimCellError(SdiError):
    """The simulated cell's child process did not start, printed no endpoints, or printed
    something else (names what and, from its log, why)."""
