"""The insertion's states, transitions and deadlines: what the machine is made of (shared by the
executive, ``sdi_hw.executive.machine``, and the diagram in ``docs/executive.md``).

Every phase of the procedure (``PHASES``) is a state with a deadline; ``next`` goes on to the
following phase, ``abort``/``fail``/``timed_out`` end in ``aborted``/``fault``, and ``retry``
then ``resume`` go back to where the executive decides it is safe. The last phase, ``verify``
(the last look after the release), ends in ``done`` when it confirmed the part in its pocket and
in ``unverified`` otherwise: a run that went to the end without a confirmed insertion, which is
a failure but not retried (the operator must look).
"""

from __future__ import annotations

import itertools
from typing import Any

from sdi_hw.config.task import Scenario
from sdi_hw.executive.options import CellOptions
from sdi_hw.run_states import OTHER_STATES, PHASES

#: Where a run ends (until a retry).
TERMINAL = ("done", "aborted", "fault", "unverified")


#: States after which moving straight up is safe: nothing of the part touches anything.
RETREAT_SAFE = frozenset({"locate_part", "locate_hole", "approach"})
#: Where a retry resumes after a failure in a state; anything else restarts from the start
#: (the operator puts the part back in its holder first). Up to the end of the first tilt
#: the grasp is the one made at δ0 (tilt keeps the contacts at A and B: Section IV), so the
#: approach, which first lifts the part out of the hole along its normal, can start again;
#: from the regrasp on, the part has slid in the fingers and only a new grasp is safe.
RESUME_FROM = {
    "locate_part": "locate_part",
    "grasp": "locate_part",
    "locate_hole": "locate_hole",
    "approach": "approach",
    "contact_g": "approach",
    "tilt": "approach",
    # The part was let go: a retry of the last look looks again.
    "verify": "verify",
}


def default_deadlines(sc: Scenario, opt: CellOptions) -> dict[str, float]:
    """Per-state deadlines (s): the planned motion time at the scenario's speeds, doubled,
    plus a fixed allowance for the linear moves and gripper commands around it."""
    sp, v, p = sc.speeds, sc.variants, sc.plan
    theta0 = p.theta0_deg if p.theta0_deg is not None else 45.0
    search = (
        sc.hole.depth_mm + opt.clearance_mm + opt.approach_offset_mm + 2 * opt.contact_extra_mm
    ) / sp.search_mm_s
    return {
        "locate_part": opt.vision_timeout_s + 5.0,
        "grasp": 30.0 + 2 * (opt.edge_clearance_mm + opt.edge_search_extra_mm) / sp.search_mm_s,
        "locate_hole": opt.vision_timeout_s + 5.0,
        "approach": 30.0 + 2 * v.pre_tilt_deg / sp.tilt_deg_s,
        "contact_g": 10.0 + 2 * search,
        "tilt": 10.0 + 2 * 90.0 / sp.tilt_deg_s,
        "regrasp": 10.0 + 2 * 90.0 / sp.regrasp_deg_s,
        "tilt2": 10.0 + 2 * (theta0 / sp.tilt_deg_s + v.spring_push_mm / sp.search_mm_s),
        "tuck": 10.0 + 2 * (90.0 / sp.tuck_deg_s + v.push_slide_mm / sp.search_mm_s),
        "release": 20.0,
        "verify": opt.vision_timeout_s + 5.0,
    }


def machine_definition(
    deadlines: dict[str, float],
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The states and transitions (shared by the executive and the diagram)."""
    states: list[dict[str, Any]] = [{"name": n, "on_enter": "_state_changed"} for n in OTHER_STATES]
    for name in PHASES:
        states.append(
            {
                "name": name,
                "timeout": deadlines[name],
                "on_timeout": ["_note_timeout", "timed_out"],
                "on_enter": ["_state_changed", "_run_phase"],
            }
        )
    trans: list[dict[str, Any]] = [{"trigger": "start", "source": "idle", "dest": PHASES[0]}]
    for a, b in itertools.pairwise(PHASES):
        trans.append({"trigger": "next", "source": a, "dest": b})
    last = PHASES[-1]
    trans += [
        {"trigger": "next", "source": last, "dest": "done", "conditions": "_verified"},
        {"trigger": "next", "source": last, "dest": "unverified", "unless": "_verified"},
    ]
    stop = "_begin_stop"
    trans += [
        {"trigger": "abort", "source": [*PHASES, "retry"], "dest": "aborted", "prepare": stop},
        {"trigger": "fail", "source": list(PHASES), "dest": "fault", "prepare": stop},
        {"trigger": "timed_out", "source": list(PHASES), "dest": "fault", "prepare": stop},
        {
            "trigger": "retry",
            "source": ["aborted", "fault"],
            "dest": "retry",
            "conditions": "_may_retry",
        },
    ]
    for name in PHASES:
        trans.append(
            {
                "trigger": "resume",
                "source": "retry",
                "dest": name,
                "conditions": lambda ev, n=name: ev.model._resume_to == n,
            }
        )
    return states, trans


def mermaid_diagram() -> str:
    """The state machine as a Mermaid ``stateDiagram-v2`` (checked into docs/executive.md)."""
    from transitions.extensions import AsyncGraphMachine

    states, trans = machine_definition({p: 1.0 for p in PHASES})
    plain = [{"name": st["name"]} for st in states]
    edges = [{k: v for k, v in t.items() if k in ("trigger", "source", "dest")} for t in trans]
    model = type("ExecutiveDiagram", (), {})()
    m = AsyncGraphMachine(
        model=model,
        states=plain,
        transitions=edges,
        initial="idle",
        auto_transitions=False,
        graph_engine="mermaid",
        title="executive",
    )
    return str(m.get_graph().draw(None)) if m.models else ""
