"""What the benches read out of a run record beyond ``sdi_hw.report.phase_spans``."""

from __future__ import annotations

import numpy as np

from sdi_hw.record.reader import RunRecord


def force_norm(r: RunRecord) -> tuple[np.ndarray, np.ndarray]:
    """The raw FT 300 frames' times (s, the record's clock) and |F| (N)."""
    w = r.topic("/ft300/wrench")
    t = np.array(r.times_s("/ft300/wrench"))
    return t, np.array([np.linalg.norm([m["fx"], m["fy"], m["fz"]]) for m in w])
