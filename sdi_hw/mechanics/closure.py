"""Force closure of a set of planar unit wrenches: an exact vectorised test and an LP reference.

A finite set W of wrenches in R³ positively spans R³ (force closure) iff no non-zero c has
c·w ≥ 0 for every w ∈ W. If such a c exists and W has rank 3, the cone of such c is pointed and
its extreme rays are normals of planes through two members of W, c = ±(wᵢ × wⱼ). So the test
is: some pair is independent, and for every independent pair and both signs, some member lies
strictly on the negative side. With K wrenches that is K(K−1)/2 cross products and dot
products, vectorised over any array of configurations — no iteration, no tolerance tuning
beyond a round-off guard.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linprog

Array = NDArray[np.float64]

#: Round-off guard: a wrench closer than this to a separating plane counts as on it (boundary
#: configurations are then *not* in force closure, as the strict definition requires).
EPS = 1e-9


def force_closure(wrenches: Array, eps: float = EPS) -> NDArray[np.bool_]:
    """Exact force-closure test for wrench sets of shape (..., K, 3) → bool array (...).

    Every c = wᵢ × wⱼ dotted with w_k is the triple product det(wᵢ, wⱼ, w_k), so each of the
    K(K−1)(K−2)/6 triple products is computed once and its sign credited to the three pairs it
    belongs to (with the sign of the permutation).
    """
    w = np.asarray(wrenches, float)
    k = w.shape[-2]
    # Component-major and contiguous, so every product below runs over packed memory.
    x, y, z = np.ascontiguousarray(np.moveaxis(w, (-2, -1), (1, 0)))  # each (K, ...)
    pairs = {(i, j): None for i in range(k) for j in range(i + 1, k)}
    cross = {}
    independent_any = np.zeros(w.shape[:-2], bool)
    positive = {}
    negative = {}
    for i, j in pairs:
        cx = y[i] * z[j] - z[i] * y[j]
        cy = z[i] * x[j] - x[i] * z[j]
        cz = x[i] * y[j] - y[i] * x[j]
        cross[i, j] = (cx, cy, cz)
        ind = (cx * cx + cy * cy + cz * cz) > eps * eps
        independent_any |= ind
        # A dependent pair spans no plane: it separates nothing, so it counts as satisfied.
        positive[i, j] = ~ind
        negative[i, j] = ~ind
    for i in range(k):
        for j in range(i + 1, k):
            cx, cy, cz = cross[i, j]
            for m in range(j + 1, k):
                t = cx * x[m] + cy * y[m] + cz * z[m]  # det(w_i, w_j, w_m)
                gt = t > eps
                lt = t < -eps
                positive[i, j] |= gt
                negative[i, j] |= lt
                positive[j, m] |= gt  # det(w_j, w_m, w_i) = +det (cyclic)
                negative[j, m] |= lt
                positive[i, m] |= lt  # det(w_i, w_m, w_j) = −det
                negative[i, m] |= gt
    ok = independent_any
    for key in pairs:
        ok &= positive[key] & negative[key]
    return ok


def force_closure_lp(wrenches: Array) -> bool:
    """Reference test by linear programming ([17]): W has rank 3 and Wk = 0 has a solution with
    every kᵢ ≥ 1 (a strictly positive null combination)."""
    w = np.asarray(wrenches, float)
    if np.linalg.matrix_rank(w, tol=1e-9) < 3:
        return False
    k = w.shape[0]
    res = linprog(
        c=np.ones(k), A_eq=w.T, b_eq=np.zeros(3), bounds=[(1.0, None)] * k, method="highs"
    )
    return bool(res.status == 0)


def in_cone(wrenches: Array, v: Array, eps: float = EPS) -> NDArray[np.bool_]:
    """Whether v (..., 3) lies in the cone of wrenches (..., K, 3), vectorised.

    v ∉ pos(W) iff some c has c·w ≥ 0 on W and c·v < 0; for a rank-3 W the candidate c are the
    ±(wᵢ × wⱼ) that keep all of W on their non-negative side (the extreme rays of the polar).
    A rank-deficient W (never the case for our contact sets) is reported as not containing v.
    """
    w = np.asarray(wrenches, float)
    v = np.asarray(v, float)
    k = w.shape[-2]
    i, j = np.triu_indices(k, 1)
    c = np.cross(w[..., i, :], w[..., j, :])
    c = np.concatenate([c, -c], axis=-2)  # (..., 2P, 3)
    norm = np.linalg.norm(c, axis=-1)
    valid = norm > eps
    c = c / np.where(valid, norm, 1.0)[..., None]
    d = np.einsum("...pk,...qk->...pq", c, w)
    polar = valid & (d >= -eps).all(axis=-1)  # extreme rays of the polar cone
    dv = np.einsum("...pk,...k->...p", c, v)
    separated = (polar & (dv < -eps)).any(axis=-1)
    rank3 = np.linalg.matrix_rank(w, tol=1e-9) == 3
    return rank3 & ~separated
