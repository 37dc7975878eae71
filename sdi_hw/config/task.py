"""The task's configuration: gripper, part, hole, friction, guards, speeds, plan and variants.

A *scenario* bundles all of these; the eight rows of the paper's Table I are presets in
``scenarios.toml`` beside this file. Values are validated on load; a bad value raises
``ConfigError`` naming the key, the value and what is allowed.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from typing import Annotated, Any, Literal

import msgspec

from sdi_hw.config.load import convert
from sdi_hw.errors import ConfigError

Pos = Annotated[float, msgspec.Meta(gt=0)]
NonNeg = Annotated[float, msgspec.Meta(ge=0)]
Mu = Annotated[float, msgspec.Meta(ge=0, le=2.0)]
Deg90 = Annotated[float, msgspec.Meta(ge=0, le=90)]


class _Strict(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    pass


class Gripper(_Strict, frozen=True, kw_only=True):
    """Parallel-jaw gripper geometry (defaults: Robotiq 2F-85 on an FT 300)."""

    model: Literal["2F-85", "2F-140"] = "2F-85"
    max_opening_mm: Annotated[float, msgspec.Meta(gt=0, le=140)] = 85.0
    finger_length_mm: Pos = 38.0
    finger_thickness_mm: Pos = 8.0
    finger_width_mm: Pos = 22.0
    #: Radius of the fan swept by finger #2 about the part's upper tip during regrasp.
    rho_mm: Pos = 20.0
    #: How far the palm's face nearest the fingertips sits behind them along the tool axis
    #: (2F-85: the fingers hang from linkages, the palm well behind the pads). The palm is
    #: ``max_opening_mm`` wide plus a finger's thickness each side; the planner keeps it off
    #: the surface round the hole (``sdi_hw.mechanics.bounds.theta_palm``), the simulated cell
    #: builds it so.
    palm_above_tips_mm: Pos = 60.0
    mass_kg: Pos = 0.925


class Part(_Strict, frozen=True, kw_only=True):
    """The thin part, modelled in the task plane as a segment of length ``length_mm``."""

    name: str = "part"
    length_mm: Annotated[float, msgspec.Meta(gt=0, le=1000)]
    thickness_mm: Annotated[float, msgspec.Meta(ge=0, le=100)]
    width_mm: Pos = 40.0
    mass_kg: Annotated[float, msgspec.Meta(gt=0, le=5)] = 0.03


class Hole(_Strict, frozen=True, kw_only=True):
    """The shallow hole; G is the corner where the part's lower tip goes first."""

    orientation: Literal["level", "vertical"] = "level"
    #: Length of the hole floor from the corner G to the far wall (must exceed the part).
    floor_mm: Pos = 100.0
    depth_mm: Pos = 6.0
    width_mm: Pos = 45.0
    #: The corner G is "concave" (a real corner) or an "extrusion" (container lid).
    corner: Literal["concave", "extrusion"] = "concave"
    #: Height of the lip that stands for G when ``corner = "extrusion"`` (mm): the planner
    #: places G against its top edge, the simulated cell builds it this tall.
    lip_mm: Pos = 3.0
    #: Walls on both sides of the hole, across the insertion plane (its z in the paper's
    #: Fig. 2), that keep the part on the plane; false: none (the paper's lego block: "no
    #: barriers to keep the lego block from moving sideways", Section V-C).
    side_walls: bool = True


class Friction(_Strict, frozen=True, kw_only=True):
    """Coulomb coefficients: A (finger #1, rubber), B (finger #2, smooth tape), G (hole)."""

    mu_a: Mu = 0.2
    mu_b: Mu = 0.2
    mu_g: Mu = 0.0


class Guard(_Strict, frozen=True, kw_only=True):
    """A force-torque threshold guard: trips after ``samples`` consecutive readings beyond it."""

    threshold_n: Pos
    samples: Annotated[int, msgspec.Meta(ge=1, le=100)] = 3
    hysteresis_n: NonNeg = 0.5
    #: Direction (task plane: x along the floor into the hole, y out of the floor, z its normal)
    #: along which the reaction force is measured; None: against the guarded move's motion.
    direction: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.hysteresis_n >= self.threshold_n:
            raise ValueError(f"key 'hysteresis_n' = {self.hysteresis_n}: must be below threshold_n")
        if self.direction is not None and sum(c * c for c in self.direction) < 1e-12:
            raise ValueError(f"key 'direction' = {list(self.direction)}: must not be zero")


class Thresholds(_Strict, frozen=True, kw_only=True):
    """Force thresholds for the guarded moves of the procedure."""

    edge_search: Guard = Guard(threshold_n=3.0)
    contact_down: Guard = Guard(threshold_n=4.0)
    contact_side: Guard = Guard(threshold_n=3.0)
    #: Abort if the wrist force ever exceeds this during a primitive.
    max_force_n: Pos = 60.0
    #: A fixed-opening tuck is compliant when this is above 0 (and below ``max_force_n``):
    #: past it the executive eases off -- opens the fingers a little so that contact B can
    #: slide down finger #2 -- instead of pushing on to the limit (``CellOptions.tuck_relief_mm``).
    tuck_soft_force_n: Annotated[float, msgspec.Meta(ge=0)] = 0.0


class Speeds(_Strict, frozen=True, kw_only=True):
    """Motion speeds and limits for each phase."""

    travel_mm_s: Annotated[float, msgspec.Meta(gt=0, le=500)] = 250.0
    approach_mm_s: Annotated[float, msgspec.Meta(gt=0, le=250)] = 100.0
    search_mm_s: Annotated[float, msgspec.Meta(gt=0, le=50)] = 5.0
    #: The primitives' rates: at most the UR10's wrist joints' 180 deg/s (the simulated cell's
    #: ``MOCAP_MAX_RATE_RAD_S``), so a speed sweep can go past the expedited profile.
    tilt_deg_s: Annotated[float, msgspec.Meta(gt=0, le=180)] = 10.0
    regrasp_deg_s: Annotated[float, msgspec.Meta(gt=0, le=180)] = 4.0
    tuck_deg_s: Annotated[float, msgspec.Meta(gt=0, le=180)] = 10.0
    accel_mm_s2: Annotated[float, msgspec.Meta(gt=0, le=2000)] = 500.0


class PlanParams(_Strict, frozen=True, kw_only=True):
    """The plan's parameters; those left out are chosen by the planner."""

    delta0_mm: Annotated[float, msgspec.Meta(gt=0)] | None = None
    theta0_deg: Annotated[float, msgspec.Meta(gt=0, lt=90)] | None = None
    eps1_deg: Annotated[float, msgspec.Meta(ge=0, lt=90)] = 20.0
    eps2_deg: Annotated[float, msgspec.Meta(ge=0, lt=90)] = 10.0
    #: Tuck ends here and the part is released: pressing it fully flat with finger #1 pins it
    #: against the hole floor (the wrist force jumps from ~10 N to 60–75 N in the last degree
    #: on the simulated cell); released at 1° it drops the last millimetre or two by itself.
    tuck_end_deg: Annotated[float, msgspec.Meta(ge=0, le=10)] = 1.0
    #: Margin kept inside (theta_l, theta_u) when the planner picks theta0.
    margin_deg: Annotated[float, msgspec.Meta(ge=0, le=20)] = 2.0


class Variants(_Strict, frozen=True, kw_only=True):
    """The paper's scenario variants (Section V-C)."""

    pre_tilt_deg: Deg90 = 0.0
    spring_push_mm: NonNeg = 0.0
    #: 0: the spring push is a linear move of ``spring_push_mm``; > 0: it is made in force
    #: mode, the arm compliant along the push only and pushing with this force (N) until the
    #: part has gone ``spring_push_mm`` (``Motion.force_push``).
    spring_push_force_n: NonNeg = 0.0
    push_slide_mm: NonNeg = 0.0
    expedited: bool = False


class Scenario(_Strict, frozen=True, kw_only=True):
    """Everything the planner and the executive need for one kind of insertion."""

    name: str
    title: str = ""
    part: Part
    gripper: Gripper = Gripper()
    hole: Hole = Hole()
    friction: Friction = Friction()
    thresholds: Thresholds = Thresholds()
    speeds: Speeds = Speeds()
    plan: PlanParams = PlanParams()
    variants: Variants = Variants()
    #: The paper's reported figures for this row of Table I, for side-by-side reports.
    paper: dict[str, float] = {}

    def __post_init__(self) -> None:
        if self.part.thickness_mm >= self.gripper.max_opening_mm:
            raise ValueError(
                f"key 'part.thickness_mm' = {self.part.thickness_mm}: "
                f"must be below gripper.max_opening_mm = {self.gripper.max_opening_mm}"
            )
        if self.plan.delta0_mm is not None and self.plan.delta0_mm >= self.part.length_mm:
            raise ValueError(
                f"key 'plan.delta0_mm' = {self.plan.delta0_mm}: "
                f"must be below part.length_mm = {self.part.length_mm}"
            )


DEFAULT_SCENARIO = "card"


def _presets() -> dict[str, Any]:
    text = resources.files("sdi_hw.config").joinpath("scenarios.toml").read_text()
    return tomllib.loads(text)


#: Tables of ``scenarios.toml`` that are not rows.
_NOT_ROWS = ("defaults", "variant")


def scenario_names() -> list[str]:
    """Names of the built-in scenarios (Table I rows), in the paper's order."""
    return [k for k in _presets() if k not in _NOT_ROWS]


def variant_names() -> list[str]:
    """Names of the built-in variants of a row (``[variant.NAME]``: the lego's open hole)."""
    return list(_presets().get("variant", {}))


def preset_names() -> list[str]:
    """Every name ``load_scenario`` takes: the rows, then the variants."""
    return scenario_names() + variant_names()


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def load_scenario(
    name: str = DEFAULT_SCENARIO, overrides: dict[str, Any] | None = None
) -> Scenario:
    """A built-in scenario by name, with optional nested overrides (validated together)."""
    presets = _presets()
    variants = presets.get("variant", {})
    if name in variants:
        extra = {k: v for k, v in variants[name].items() if k != "of"}
        data = _merge(_merge(presets.get("defaults", {}), presets[variants[name]["of"]]), extra)
    elif name in presets and name not in _NOT_ROWS:
        data = _merge(presets.get("defaults", {}), presets[name])
    else:
        raise ConfigError(f"unknown scenario {name!r}: choose one of {', '.join(preset_names())}")
    data["name"] = name
    if overrides:
        data = _merge(data, overrides)
    try:
        return convert(data, Scenario, source=f"scenario {name}")
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"scenario {name}: {exc}") from None
