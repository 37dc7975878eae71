"""The container's lip at G (``hole.lip_mm``, ``hole.corner = "extrusion"``): one config field
that both the planner (where G is against the lip's top edge) and the simulated cell (how tall
the lip is built) read."""

from __future__ import annotations

import msgspec
import mujoco
import numpy as np
import pytest

from sdi_hw.config import load_scenario
from sdi_hw.fakes.world.mujoco_world import MujocoWorld
from sdi_hw.planner import plan


def _lid(lip_mm: float):
    sc = load_scenario("lid")
    return msgspec.structs.replace(sc, hole=msgspec.structs.replace(sc.hole, lip_mm=lip_mm))


def test_lid_scenario_sets_its_lip() -> None:
    sc = load_scenario("lid")
    assert sc.hole.corner == "extrusion"
    assert sc.hole.lip_mm == pytest.approx(3.0)


def test_planner_places_g_on_the_configured_lip() -> None:
    """Below the angle where the part's upper corner clears the lip (t cos θ > h), the end face
    rests on the lip's top edge and the tool is h tan θ (not t sin θ) from it: a taller lip moves
    the planned tool pose of the second tilt."""
    thickness = load_scenario("lid").part.thickness_mm
    by_lip = {}
    for lip in (2.0, 3.0, 5.0):
        p = plan(_lid(lip))
        assert p.feasible
        by_lip[lip] = {round(w.theta_deg, 3): w for w in p.path if w.primitive == "tilt2"}
    for theta in (10.0, 5.0):
        xs = [by_lip[lip][theta].tcp_xy_mm for lip in (2.0, 3.0, 5.0)]
        assert not np.allclose(xs[0], xs[1]) and not np.allclose(xs[1], xs[2])
        # The lip sets the part's effective thickness at G: h / cos θ, below t.
        for lip in (2.0, 3.0, 5.0):
            assert lip / np.cos(np.radians(theta)) < thickness


def test_world_builds_the_configured_lip() -> None:
    for lip in (3.0, 4.5):
        w = MujocoWorld(_lid(lip))
        g = mujoco.mj_name2id(w.model, mujoco.mjtObj.mjOBJ_GEOM, "hole_wall_corner")
        assert 2 * float(w.model.geom_size[g][2]) == pytest.approx(lip / 1000)
