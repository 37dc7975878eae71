"""Quasistatic equilibrium during regrasp, with B sliding and the part's weight (Section IV-D).

While ψ increases, the part's upper end slides on finger #2, so only one friction edge at B is
active. If the contacts are still in force closure with that edge, any load is resisted. If
not, the weight may still be balanced: the configuration is in equilibrium when the negated
weight wrench lies in the cone of the active contact wrenches — the LP form of the paper's
moment-labelling argument (the line of g misses the intersection of the "+" regions and has a
negative moment about every point of it). The hole may be tilted from level (gravity along −y
of the task plane) to vertical (gravity along −x, towards the corner wall).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sdi_hw.mechanics.closure import force_closure, in_cone
from sdi_hw.mechanics.contacts import ContactModel, contact_wrenches, weight_wrench


def gravity_for_hole_tilt(tilt_deg: float) -> NDArray[np.float64]:
    """Gravity in the task plane for a hole tilted ``tilt_deg`` from level (0) to vertical (90)."""
    a = np.radians(tilt_deg)
    return np.array([-np.sin(a), -np.cos(a)])


def in_equilibrium(
    gamma: ArrayLike,
    theta: ArrayLike,
    psi: ArrayLike,
    model: ContactModel = ContactModel(),
    *,
    gravity: ArrayLike = (0.0, -1.0),
    b_sliding: bool = True,
) -> NDArray[np.bool_]:
    """Vectorised: force closure with the active contacts, or the weight balanced by them."""
    w = contact_wrenches(gamma, theta, psi, model, b_sliding=b_sliding)
    closure = force_closure(w)
    load = -weight_wrench(
        np.broadcast_to(np.asarray(theta, float), w.shape[:-2]), gravity, model.tau
    )
    return closure | in_cone(w, load)
