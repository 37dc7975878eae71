"""The cyclic garbage collector's pauses kept short in a process with a real-time loop.

A full (generation 2) collection walks every tracked object with the GIL held. The service's
interpreter holds ~140,000 of them after its imports (numpy, scipy, msgspec, the drivers, the
executive): 75 ms of CPU per full collection on the project's VM, 180–530 ms of wall time under
load (measured in ``sdi service --sim`` with ``gc.callbacks``), at moments the collector
chooses — in the middle of a run, longer than the control program's 100 ms heartbeat and far
longer than an abort's budget. The simulated cell's process took 74–137 ms pauses the same way.

``freeze_setup_heap`` is called once a process has built what it keeps for its whole life
(modules, classes, the connected devices): one collection, then ``gc.freeze`` moves every
survivor to the permanent generation, which no later collection walks. Later collections see
only what was made since (a run's objects) and stay short; garbage made later is collected as
before. The price: a cycle among the frozen objects that becomes garbage later is never
collected (the first simulated cell's links, once, when the service rebuilds it).
"""

from __future__ import annotations

import gc


def freeze_setup_heap() -> int:
    """Collect once and freeze the survivors (call once the process is set up); returns how
    many objects are frozen now."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()
