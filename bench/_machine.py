"""Machine description written into every benchmark's JSON."""

from __future__ import annotations

import os
import platform
import sys
import time


def machine() -> dict:
    """Where and when a benchmark ran (other work may share the machine: say so)."""
    try:
        load = os.getloadavg()
    except OSError:
        load = (float("nan"),) * 3
    return {
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "loadavg_1_5_15": [round(x, 2) for x in load],
        "when_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "note": "shared 2-core VM; other work may have been running (see loadavg)",
    }
