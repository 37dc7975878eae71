"""Forward kinematics of the UR arms (standard DH), for checking joint targets against the
workspace, and the arm models the driver knows.

Only the driver's own limit checks use it; the controller does the real kinematics. This is
written apart from the fake controller's kinematics (the two meet only on the wire) and the
tests check that they agree.

DH lengths: Universal Robots, "DH Parameters for calculations of kinematics and dynamics",
https://www.universal-robots.com/articles/ur/application-installation/dh-parameters-for-calculations-of-kinematics-and-dynamics/
— d1, a2, a3, d4, d5, d6 per model (a1 = a4 = a5 = a6 = d2 = d3 = 0, every θ offset 0,
α = π/2, 0, 0, π/2, −π/2, 0). Reach and rated payload: the models' data sheets.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from sdi_hw.drivers.ur.errors import UnsupportedModel
from sdi_hw.geometry import matrix_to_pose, pose_to_matrix

ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)


@dataclass(frozen=True, slots=True)
class ArmModel:
    """One UR arm: its DH lengths, reach and rated payload."""

    name: str
    d1: float
    a2: float
    a3: float
    d4: float
    d5: float
    d6: float
    reach_m: float
    payload_kg: float

    @property
    def d(self) -> tuple[float, ...]:
        return (self.d1, 0.0, 0.0, self.d4, self.d5, self.d6)

    @property
    def a(self) -> tuple[float, ...]:
        return (0.0, self.a2, self.a3, 0.0, 0.0, 0.0)

    @property
    def cb3(self) -> bool:
        """A CB3 arm (software 3.x); the others are e-Series (5.x)."""
        return not self.name.endswith("e")


#: name: (d1, a2, a3, d4, d5, d6) m, reach m, payload kg.
_TABLE = {
    "UR3e": ((0.15185, -0.24355, -0.2132, 0.13105, 0.08535, 0.0921), 0.5, 3.0),
    "UR5e": ((0.1625, -0.425, -0.3922, 0.1333, 0.0997, 0.0996), 0.85, 5.0),
    "UR10e": ((0.1807, -0.6127, -0.57155, 0.17415, 0.11985, 0.11655), 1.3, 12.5),
    "UR16e": ((0.1807, -0.4784, -0.36, 0.17415, 0.11985, 0.11655), 0.9, 16.0),
    "UR10": ((0.1273, -0.612, -0.5723, 0.163941, 0.1157, 0.0922), 1.3, 10.0),
}
MODELS: dict[str, ArmModel] = {
    name: ArmModel(name, *dh, reach_m=reach, payload_kg=kg)
    for name, (dh, reach, kg) in _TABLE.items()
}


def arm_model(name: str) -> ArmModel:
    """The model called ``name`` (``UR10e``; case-insensitive)."""
    for key, model in MODELS.items():
        if key.lower() == name.strip().lower():
            return model
    raise UnsupportedModel(f"no kinematics for a {name!r}: the driver knows {', '.join(MODELS)}")


def reported_model(robot_model: str, software_major: int) -> ArmModel:
    """The arm a controller means by ``get robot model`` (``UR10``) on software of this major
    version: the dashboard names the arm without its series, which the software tells (3.x CB3,
    5.x e-Series), as URCL's ``robotSeriesFromTypeAndVersion`` does."""
    base = robot_model.strip()
    if base.lower().endswith("e"):
        base = base[:-1]
    name = base if software_major < 5 else base + "e"
    try:
        return arm_model(name)
    except UnsupportedModel:
        series = "CB3" if software_major < 5 else "e-Series"
        raise UnsupportedModel(
            f"the controller reports a {robot_model.strip()} on software {software_major}.x "
            f"({series}): the driver has kinematics only for {', '.join(MODELS)}"
        ) from None


def flange_matrix(q: Iterable[float], model: ArmModel) -> np.ndarray:
    """4×4 base→flange transform of ``model`` for joint angles ``q`` (rad)."""
    t = np.eye(4)
    for theta, d, a, alpha in zip(q, model.d, model.a, ALPHA, strict=True):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        t = t @ np.array(
            [
                [ct, -st * ca, st * sa, a * ct],
                [st, ct * ca, -ct * sa, a * st],
                [0.0, sa, ca, d],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    return t


def tcp_pose(q: Iterable[float], tcp: Sequence[float], model: ArmModel) -> np.ndarray:
    """UR pose of the TCP (offset ``tcp`` from the flange) of ``model`` for joints ``q``."""
    return matrix_to_pose(flange_matrix(q, model) @ pose_to_matrix(tcp))
