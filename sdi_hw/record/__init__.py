"""Run records: one MCAP file per run (``writer``), read back even after a crash (``reader``)."""

from sdi_hw.record.errors import RecordWriteFailed
from sdi_hw.record.reader import RunRecord, read_record
from sdi_hw.record.writer import RunRecorder

__all__ = ["RecordWriteFailed", "RunRecord", "RunRecorder", "read_record"]
