"""The names of the executive's states, in the core so that every layer can name them: the
executive builds its machine from them (``sdi_hw.executive.states``) and the simulated cell's
faults file keys faults to them (``on_state``, ``sdi_hw.fakes.faults``) without either layer
importing the other."""

from __future__ import annotations

#: The insertion's phases, in order: each is a state of the machine with a deadline.
PHASES: tuple[str, ...] = (
    "locate_part",
    "grasp",
    "locate_hole",
    "approach",
    "contact_g",
    "tilt",
    "regrasp",
    "tilt2",
    "tuck",
    "release",
    "verify",
)
#: The states around the phases: before the start, the four ends, and a retry's way back.
OTHER_STATES: tuple[str, ...] = ("idle", "done", "aborted", "fault", "unverified", "retry")
#: Every state of the machine.
STATES: tuple[str, ...] = (*PHASES, *OTHER_STATES)
