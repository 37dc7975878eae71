"""Force closure: the vectorised test against linear programming, the paper's 39°, nesting."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from sdi_hw.mechanics import (
    ContactModel,
    contact_wrenches,
    force_closure,
    force_closure_lp,
    grasp_map,
)
from sdi_hw.mechanics.bounds import theta_upper
from sdi_hw.mechanics.closure import in_cone
from sdi_hw.mechanics.contacts import weight_wrench


def _random_configs(n: int, seed: int):
    rng = np.random.default_rng(seed)
    gamma = rng.uniform(0.02, 0.98, n)
    theta = rng.uniform(0.0, np.pi / 2, n)
    psi = rng.uniform(0.0, np.pi / 2, n)
    return gamma, theta, psi


@pytest.mark.slow
@pytest.mark.parametrize(
    ("model", "b_sliding", "seed"),
    [
        (ContactModel(0.2, 0.2, 0.0, 0.0), False, 1),
        (ContactModel(0.5, 0.1, 0.3, 0.08), False, 2),
        (ContactModel(0.4, 0.2, 0.0, 0.02), True, 3),
        (ContactModel(1.0, 0.05, 0.1, 0.0), False, 4),
    ],
)
def test_vectorised_matches_lp_on_2500_random_configurations_each(model, b_sliding, seed) -> None:
    # Four models × 2,500 = 10,000 random configurations in all.
    g, th, ps = _random_configs(2500, seed)
    w = contact_wrenches(g, th, ps, model, b_sliding=b_sliding)
    fast = force_closure(w)
    slow = np.array([force_closure_lp(x) for x in w])
    assert 0.05 < fast.mean() < 0.95, "the sample must contain both outcomes to mean anything"
    mismatches = np.flatnonzero(fast != slow)
    assert mismatches.size == 0, f"disagree at {mismatches[:5]} of {len(fast)}"


def test_known_sets() -> None:
    # Four unit wrenches along ±x, ±y and a pair of opposite moments: force closure.
    e = np.eye(3)
    closed = np.array([e[0], -e[0], e[1], -e[1], e[2] + e[0], -e[2] - e[0]])
    assert force_closure(closed)
    assert not force_closure(closed[:-1])  # no negative moment left
    assert not force_closure(np.array([e[0], -e[0], e[1], -e[1]]))  # rank 2
    assert not force_closure(np.array([e[0], e[0], e[0]]))  # rank 1
    assert force_closure(np.stack([closed, closed])).tolist() == [True, True]


def test_paper_example_theta_u_is_39_degrees() -> None:
    # Friction 0.2 at A and B, G frictionless, γ = 0.4 → θ_u = 39° (Section IV-C).
    assert theta_upper(0.4, ContactModel(0.2, 0.2, 0.0)) == pytest.approx(39.0, abs=0.5)
    # With the caption's "aperture 0.2 rad" read as μ = tan 0.2 it is 39.0° to a tenth.
    mu = float(np.tan(0.2))
    assert theta_upper(0.4, ContactModel(mu, mu, 0.0)) == pytest.approx(39.0, abs=0.1)


def test_more_friction_raises_theta_u() -> None:
    lo = theta_upper(0.4, ContactModel(0.2, 0.2, 0.0))
    assert theta_upper(0.4, ContactModel(0.4, 0.4, 0.0)) > lo
    assert theta_upper(0.4, ContactModel(0.2, 0.2, 0.2)) > lo


def test_regions_nest_smaller_gamma_contains_larger() -> None:
    gm = grasp_map(model=ContactModel(0.2, 0.2, 0.0))
    c = gm.closure
    assert c.shape == (9, 90, 90)
    for k in range(8):
        # every grasp of γ_{k+1} is a grasp of γ_k (a subset), and strictly fewer
        assert not (c[k + 1] & ~c[k]).any()
        assert c[k + 1].sum() < c[k].sum()
    b = gm.boundary()
    assert (np.diff(b, axis=0) <= 1e-6).all()


def test_region_lies_under_its_boundary() -> None:
    gm = grasp_map(gammas=[0.3, 0.6], model=ContactModel(0.3, 0.3, 0.0))
    b = gm.boundary()
    for k in range(2):
        below = gm.thetas_deg[:, None] < b[k][None, :] - 0.02
        above = gm.thetas_deg[:, None] > b[k][None, :] + 0.02
        assert gm.closure[k][below].all() and not gm.closure[k][above].any()


def _in_cone_lp(w: np.ndarray, v: np.ndarray) -> bool:
    res = linprog(np.zeros(len(w)), A_eq=w.T, b_eq=v, bounds=[(0, None)] * len(w), method="highs")
    return res.status == 0


@pytest.mark.parametrize("gravity", [(0.0, -1.0), (-1.0, 0.0), (-0.6, -0.8), (1.0, 0.0)])
def test_weight_balance_matches_lp(gravity) -> None:
    g, th, ps = _random_configs(600, 7)
    model = ContactModel(0.3, 0.2, 0.0, 0.0)
    w = contact_wrenches(g, th, ps, model, b_sliding=True)
    load = -weight_wrench(th, gravity)
    fast = in_cone(w, load)
    slow = np.array([_in_cone_lp(w[i], load[i]) for i in range(len(g))])
    assert (fast == slow).all()
    if gravity == (0.0, -1.0):
        # a level floor carries the weight in every configuration (the LP agrees, above)
        assert fast.all()
    else:
        assert 0.05 < fast.mean() < 0.95
