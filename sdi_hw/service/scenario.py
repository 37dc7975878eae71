"""A ``start`` request as a validated scenario: the preset plus the request's overrides.

The runner calls ``scenario_for`` before anything moves; a bad name or value raises
``ConfigError`` naming the key, which the server sends back as a refusal.
"""

from __future__ import annotations

from typing import Any

import msgspec

from sdi_hw.config.task import Scenario, load_scenario
from sdi_hw.service.protocol import Overrides, Start

#: Override field → (section, key) of the scenario (``mu_ab`` sets both of A and B first).
_TARGETS: dict[str, tuple[str, str]] = {
    "length_mm": ("part", "length_mm"),
    "thickness_mm": ("part", "thickness_mm"),
    "delta0_mm": ("plan", "delta0_mm"),
    "theta0_deg": ("plan", "theta0_deg"),
    "eps1_deg": ("plan", "eps1_deg"),
    "eps2_deg": ("plan", "eps2_deg"),
    "mu_a": ("friction", "mu_a"),
    "mu_b": ("friction", "mu_b"),
    "mu_g": ("friction", "mu_g"),
    "rho_mm": ("gripper", "rho_mm"),
    "max_opening_mm": ("gripper", "max_opening_mm"),
}


def nested_overrides(o: Overrides) -> dict[str, dict[str, Any]]:
    """``load_scenario``'s nested overrides (``"auto"`` → None: the planner chooses)."""
    given = msgspec.structs.asdict(o)
    out: dict[str, dict[str, Any]] = {}
    if given.get("mu_ab") is not None:
        out.setdefault("friction", {}).update(mu_a=given["mu_ab"], mu_b=given["mu_ab"])
    for name, (section, key) in _TARGETS.items():
        value = given.get(name)
        if value is not None:
            out.setdefault(section, {})[key] = None if value == "auto" else value
    return out


def scenario_for(request: Start, default: str) -> Scenario:
    """The scenario a ``start`` asks for (``default``: the cell's own, when it names none)."""
    return load_scenario(request.scenario or default, nested_overrides(request.overrides) or None)
