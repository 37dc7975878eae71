"""The cyclic garbage collector's pauses kept short in a process with a real-time loop.

A full (generation 2) collection walks every tracked object with the GIL held. The service's
interpreter holds ~120,000 of them after its imports (numpy, scipy, msgspec, the drivers, the
executive), the simulated cell's ~72,000: 40–145 ms of CPU per full pass in the service and
28–61 ms in the cell on the project's VM, up to a second of wall time under load (measured with
``gc.callbacks``), at moments the collector chooses. A long-lived service meets them in the
middle of a run: longer than the control program's 100 ms heartbeat and far longer than an
abort's budget.

``freeze_setup_heap`` is called once a process has built what it keeps for its whole life
(modules, classes, the connected devices): one collection, then ``gc.freeze`` moves every
survivor to the permanent generation, which no later collection walks. Later collections see
only what was made since (a run's objects) and stay short; garbage made later is collected as
before. The price: a cycle among the frozen objects that becomes garbage later is never
collected; frozen before any device is connected, those are the imports' objects, which live
as long as the process.
"""

from __future__ import annotations

import gc


def freeze_setup_heap() -> int:
    """Collect once and freeze the survivors (call once the process is set up); returns how
    many objects are frozen now."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()
