"""Refuse a run before anything moves: the plan must be feasible and fit the scenario and cell.

``checked_run`` plans (unless given a plan) and checks, once: the executive of a checked run
(``Executive.for_run``, what ``sdi_hw.executive.session`` starts) does not check again.
"""

from __future__ import annotations

from dataclasses import dataclass

from sdi_hw.config.task import Scenario
from sdi_hw.executive.errors import ScenarioRefused
from sdi_hw.executive.options import CellOptions
from sdi_hw.executive.ports import PlanLike
from sdi_hw.planner import plan as plan_scenario

#: The primitives a plan's path must contain, in this order.
PRIMITIVES = ("tilt", "regrasp", "tilt2", "tuck")


@dataclass(frozen=True)
class CheckedRun:
    """A scenario, its plan and the cell options, accepted together by ``check_run``."""

    scenario: Scenario
    plan: PlanLike
    options: CellOptions


def checked_run(
    sc: Scenario, plan: PlanLike | None = None, options: CellOptions | None = None
) -> CheckedRun:
    """Plan ``sc`` with ``sdi_hw.planner`` unless ``plan`` is given, and check the three together;
    ``ScenarioRefused`` (naming the value and the rule) before anything moves. The planner is
    CPU work: an event loop runs this in a thread."""
    opt = options or CellOptions()
    if plan is None:
        try:
            plan = plan_scenario(sc)
        except (ValueError, ArithmeticError) as exc:
            raise ScenarioRefused(f"scenario {sc.name}: the planner failed: {exc}") from exc
    check_run(sc, plan, opt)
    return CheckedRun(sc, plan, opt)


def check_run(sc: Scenario, plan: PlanLike, opt: CellOptions) -> None:
    """Raise ``ScenarioRefused`` naming the value and the rule it breaks."""
    name = sc.name
    if not plan.feasible:
        raise ScenarioRefused(f"scenario {name}: the plan is infeasible: {plan.reason}")
    if not 0 < plan.delta0_mm < sc.part.length_mm:
        raise ScenarioRefused(
            f"scenario {name}: delta0_mm = {plan.delta0_mm}: must be in (0, part.length_mm = "
            f"{sc.part.length_mm})"
        )
    if not 0 < plan.theta0_deg < 90:
        raise ScenarioRefused(
            f"scenario {name}: theta0_deg = {plan.theta0_deg}: must be in (0, 90)"
        )
    seen = [w.primitive for w in plan.path]
    order = [p for i, p in enumerate(seen) if i == 0 or seen[i - 1] != p]
    if order != list(PRIMITIVES):
        raise ScenarioRefused(
            f"scenario {name}: the plan's path runs {order}: must run {list(PRIMITIVES)}"
        )
    tilt = [w for w in plan.path if w.primitive == "tilt"]
    if max(w.theta_deg for w in tilt) < 90 - 1e-6:
        raise ScenarioRefused(f"scenario {name}: the plan's tilt does not start at theta = 90 deg")
    contact = 90.0 - sc.variants.pre_tilt_deg
    if contact < plan.theta0_deg:
        raise ScenarioRefused(
            f"scenario {name}: variants.pre_tilt_deg = {sc.variants.pre_tilt_deg}: contact at "
            f"theta {contact} deg would be past theta0 = {plan.theta0_deg} deg"
        )
    widest = max(w.opening_mm for w in plan.path)
    if widest > sc.gripper.max_opening_mm:
        raise ScenarioRefused(
            f"scenario {name}: the plan opens the gripper to {widest:.1f} mm: beyond "
            f"gripper.max_opening_mm = {sc.gripper.max_opening_mm}"
        )
    if min(w.opening_mm for w in plan.path) < 0:
        raise ScenarioRefused(f"scenario {name}: the plan has a negative opening")
    room = sc.hole.floor_mm - sc.part.length_mm
    if sc.variants.push_slide_mm > room:
        raise ScenarioRefused(
            f"scenario {name}: variants.push_slide_mm = {sc.variants.push_slide_mm}: more than "
            f"the {room:.1f} mm left between the part and the hole's far wall"
        )
    if sc.variants.spring_push_mm >= sc.part.length_mm / 2:
        raise ScenarioRefused(
            f"scenario {name}: variants.spring_push_mm = {sc.variants.spring_push_mm}: must be "
            f"below half the part's length"
        )
    push_n = sc.variants.spring_push_force_n
    if push_n > 0 and sc.variants.spring_push_mm <= 0:
        raise ScenarioRefused(
            f"scenario {name}: variants.spring_push_force_n = {push_n} needs a push "
            f"(variants.spring_push_mm > 0)"
        )
    if push_n >= sc.thresholds.max_force_n:
        raise ScenarioRefused(
            f"scenario {name}: variants.spring_push_force_n = {push_n}: must be below "
            f"thresholds.max_force_n = {sc.thresholds.max_force_n}"
        )
    if room <= 0:
        raise ScenarioRefused(
            f"scenario {name}: hole.floor_mm = {sc.hole.floor_mm}: must exceed part.length_mm"
        )
    if opt.retreat_mm <= 0 or opt.clearance_mm <= 0:
        raise ScenarioRefused("cell options: retreat_mm and clearance_mm must be positive")
