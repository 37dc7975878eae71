"""Contact geometry and unit contact wrenches of the planar model (Fig. 2).

Task plane: G (the hole corner) at the origin, x along the hole floor into the hole, y along the
corner wall (the floor's normal). Lengths are in units of the part length ℓ (so γ = δ/ℓ and the
thickness is τ = t/ℓ); force closure does not depend on the unit of length.

- The part's lower face runs from G at angle θ: u = (cos θ, sin θ); its upper face is offset
  by τ along n = (−sin θ, cos θ).
- A: the tip of finger #1 on the upper face, γ from the upper end: A = (1 − γ)u + τn. Its
  normal is the face's: finger #1 pushes along −n.
- B: the part's upper end (its lower corner, B = u) on the face of finger #2. The fingers
  point along f = R(ψ)(−u); finger #2 pushes along R(ψ)n, the normal of its face.
- G: two normals, the floor's (0, 1) and the wall's (1, 0).

Friction convention: Coulomb coefficient μ; the friction cone is spanned by the two unit
wrenches of the forces n ± μt (half-angle atan μ). The paper's Fig. 3 caption gives the cones
an "aperture of 0.2 rad", which is μ = tan 0.2 = 0.2027; its text says μ = 0.2. Both are
within half a degree of each other in θ_u. G is frictionless by default; with μ_G the floor and
wall normals widen by the cone angle, as in Fig. 2(c).

A planar wrench is (f_x, f_y, m) with m the moment about G.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ContactModel:
    """Friction at each contact and the part's non-dimensional thickness τ = t/ℓ."""

    mu_a: float = 0.2
    mu_b: float = 0.2
    mu_g: float = 0.0
    tau: float = 0.0


def _unit(v: Array) -> Array:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _wrench(point: Array, force: Array) -> Array:
    m = point[..., 0] * force[..., 1] - point[..., 1] * force[..., 0]
    return np.concatenate([force, m[..., None]], axis=-1)


def frames(theta: ArrayLike, psi: ArrayLike) -> tuple[Array, Array, Array, Array]:
    """Broadcast θ, ψ (rad) → (u, n, n_b, t_b): part axis, upper-face normal, finger-#2 normal
    (pushing on the part) and finger-#2 face direction (along f, towards the fingertips)."""
    th, ps = np.broadcast_arrays(np.asarray(theta, float), np.asarray(psi, float))
    u = np.stack([np.cos(th), np.sin(th)], axis=-1)
    n = np.stack([-np.sin(th), np.cos(th)], axis=-1)
    c, s = np.cos(ps)[..., None], np.sin(ps)[..., None]
    n_b = c * n + s * np.stack([-n[..., 1], n[..., 0]], axis=-1)  # R(ψ) n
    f = -(c * u + s * np.stack([-u[..., 1], u[..., 0]], axis=-1))  # R(ψ)(−u)
    return u, n, n_b, f


def contact_points(gamma: ArrayLike, theta: ArrayLike, tau: float = 0.0) -> tuple[Array, Array]:
    """A and B in the task plane (units of ℓ)."""
    g = np.asarray(gamma, float)
    u, n, _, _ = frames(theta, 0.0)
    a = (1.0 - g)[..., None] * u + tau * n
    return a, u.copy()


def contact_wrenches(
    gamma: ArrayLike,
    theta: ArrayLike,
    psi: ArrayLike,
    model: ContactModel = ContactModel(),
    *,
    b_sliding: bool = False,
) -> Array:
    """Unit contact wrenches, shape (..., K, 3), for arrays of configurations (rad).

    Order: A (two cone edges), B (two edges, or with ``b_sliding`` only the edge opposing
    B's slide towards finger #2's tip during regrasp: Fig. 2(c, d)), G floor and wall (each
    widened to its cone edges when μ_G > 0).
    """
    gamma, theta, psi = np.broadcast_arrays(
        np.asarray(gamma, float), np.asarray(theta, float), np.asarray(psi, float)
    )
    u, n, n_b, f = frames(theta, psi)
    a = (1.0 - gamma)[..., None] * u + model.tau * n
    b = u
    ws = [_wrench(a, _unit(-n + s * model.mu_a * u)) for s in (1.0, -1.0)]
    if b_sliding:
        # B slides along finger #2's face towards its tip (+f): friction on the part is along −f.
        ws.append(_wrench(b, _unit(n_b - model.mu_b * f)))
    else:
        ws += [_wrench(b, _unit(n_b + s * model.mu_b * f)) for s in (1.0, -1.0)]
    shape = theta.shape
    one, zero = np.ones(shape), np.zeros(shape)
    mu = model.mu_g
    if mu > 0:
        normals = [(mu, 1.0), (-mu, 1.0), (1.0, mu), (1.0, -mu)]
    else:
        normals = [(0.0, 1.0), (1.0, 0.0)]
    for fx, fy in normals:
        v = _unit(np.stack([fx * one, fy * one], axis=-1))
        ws.append(np.concatenate([v, zero[..., None]], axis=-1))
    return np.stack(ws, axis=-2)


def weight_wrench(theta: ArrayLike, gravity: ArrayLike = (0.0, -1.0), tau: float = 0.0) -> Array:
    """The part's weight as a unit planar wrench at its centre, for gravity direction ``gravity``
    in the task plane ((0, −1) for a level hole, (−1, 0) for a hole in a vertical wall)."""
    u, n, _, _ = frames(theta, 0.0)
    c = 0.5 * u + 0.5 * tau * n
    g = _unit(np.broadcast_to(np.asarray(gravity, float), c.shape))
    return _wrench(c, g)


def pad_wrenches(gamma: ArrayLike, theta: ArrayLike, model: ContactModel = ContactModel()) -> Array:
    """The far ends of the two finger pads at ψ = 0, shape (..., 4, 3).

    At ψ = 0 the pads lie flat on the part over the length δ: finger #1 on the upper face from
    A to the upper end, finger #2 on the lower face from the upper end back to (ℓ − δ). A line
    contact is modelled by its two end points, so adding these ends to A and B gives the grasp
    that holds the part upright before the first tilt.
    """
    g, th = np.broadcast_arrays(np.asarray(gamma, float), np.asarray(theta, float))
    u, n, _, _ = frames(th, 0.0)
    end1 = u + model.tau * n
    end2 = (1.0 - g)[..., None] * u
    ws = [_wrench(end1, _unit(-n + s * model.mu_a * u)) for s in (1.0, -1.0)]
    ws += [_wrench(end2, _unit(n + s * model.mu_b * u)) for s in (1.0, -1.0)]
    return np.stack(ws, axis=-2)
