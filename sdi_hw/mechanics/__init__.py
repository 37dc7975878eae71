"""The paper's planar quasistatic model of shallow-depth insertion (pure numpy/scipy).

- ``contacts``: contact points, normals and unit contact wrenches at A, B and G.
- ``closure``: the exact vectorised force-closure test and the LP reference.
- ``equilibrium``: regrasp with B sliding and the part's weight (Section IV-D).
- ``grasp_map``: the (γ, θ, ψ) map of Fig. 3 and its boundary θ_max(ψ).
- ``bounds``: θ_u, θ_ℓ, and the choice of δ0 and θ0 (Section IV-C).
- ``primitives``: tilt, regrasp and tuck kinematics (Section IV-B, IV-D).
"""

from sdi_hw.mechanics.closure import force_closure, force_closure_lp
from sdi_hw.mechanics.contacts import ContactModel, contact_wrenches
from sdi_hw.mechanics.equilibrium import in_equilibrium
from sdi_hw.mechanics.grasp_map import GraspMap, grasp_map, theta_max

__all__ = [
    "ContactModel",
    "GraspMap",
    "contact_wrenches",
    "force_closure",
    "force_closure_lp",
    "grasp_map",
    "in_equilibrium",
    "theta_max",
]
