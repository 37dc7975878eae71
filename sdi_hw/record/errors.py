"""The run record's errors."""

from __future__ import annotations

from sdi_hw.errors import SdiError


class RecordWriteFailed(SdiError):
    """The run record could not be written on (a full disk, an I/O error, a message that
    does not encode): what was written up to the last finished chunk reads back."""
