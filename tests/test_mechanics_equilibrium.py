"""Regrasp with B sliding and the weight (Section IV-D), from a level hole to a vertical one."""

from __future__ import annotations

import numpy as np
import pytest

from sdi_hw.mechanics import ContactModel, contact_wrenches, force_closure, in_equilibrium
from sdi_hw.mechanics.equilibrium import gravity_for_hole_tilt

CARD = ContactModel(0.5, 0.2, 0.0, 5 / 85)
PSI = np.radians(np.linspace(0, 70, 71))


def test_sliding_b_loses_force_closure_at_large_theta() -> None:
    static = force_closure(contact_wrenches(40 / 85, np.radians(60), PSI, CARD))
    sliding = force_closure(contact_wrenches(40 / 85, np.radians(60), PSI, CARD, b_sliding=True))
    assert sliding.sum() < static.sum()
    assert not sliding.all()


@pytest.mark.parametrize("tilt_deg", [0, 15, 30, 45, 60, 75, 90])
def test_weight_keeps_regrasp_in_equilibrium_from_level_to_vertical(tilt_deg: float) -> None:
    g = gravity_for_hole_tilt(tilt_deg)
    eq = in_equilibrium(40 / 85, np.radians(60), PSI, CARD, gravity=g)
    assert eq.all()


def test_gravity_pulling_the_part_off_the_corner_breaks_equilibrium() -> None:
    # tilted past vertical the other way (gravity along +x, away from the corner wall)
    eq = in_equilibrium(40 / 85, np.radians(60), PSI, CARD, gravity=(1.0, 0.0))
    fc = force_closure(contact_wrenches(40 / 85, np.radians(60), PSI, CARD, b_sliding=True))
    assert (eq == fc).all() and not eq.all()


def test_gravity_directions() -> None:
    assert np.allclose(gravity_for_hole_tilt(0), [0, -1])
    assert np.allclose(gravity_for_hole_tilt(90), [-1, 0])
