"""The arms the fake controller can be: geometry, limits and what the controller reports.

DH parameters (standard convention, θ offsets 0): Universal Robots, "DH Parameters for
calculations of kinematics and dynamics",
https://www.universal-robots.com/articles/ur/application-installation/dh-parameters-for-calculations-of-kinematics-and-dynamics/
(UR3e, UR5e, UR10e, UR16e and the CB3 UR10). Joint speed limits and rated payloads: the
models' user manuals (UR's joint_limits.yaml in Universal_Robots_ROS2_Description quotes them).

What a controller says about its arm: CONFIGURATION_DATA's ``robotType`` on the primary
interface (UR5 = 1, UR10 = 2, UR3 = 3, UR16 = 4, as URCL's ``RobotType`` has it) names the arm
without its series, and so does the dashboard's ``get robot model`` (``UR10`` on a UR10e as on a
UR10); the series follows from the software: 3.x is CB3, 5.x e-Series (URCL's
``robotSeriesFromTypeAndVersion``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Six = tuple[float, float, float, float, float, float]

#: DH α of joints 1–6: the same for every UR arm.
ALPHA: Six = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)


@dataclass(frozen=True, slots=True)
class RobotModel:
    """One arm model."""

    name: str  # UR10e
    type_name: str  # UR10: what ``get robot model`` answers
    robot_type: int  # CONFIGURATION_DATA robotType
    series: str  # "CB3" or "e-Series"
    d: Six  # DH d (m)
    a: Six  # DH a (m)
    qd_max_deg_s: Six  # joint speed limits
    payload_kg: float
    serial_number: str  # what ``get serial number`` answers

    @property
    def software(self) -> str:
        """The PolyScope line this arm runs: ``3.x`` (CB3) or ``5.x`` (e-Series)."""
        return "3.x" if self.series == "CB3" else "5.x"


_E_SPEEDS: Six = (120.0, 120.0, 180.0, 180.0, 180.0, 180.0)

MODELS: dict[str, RobotModel] = {
    m.name: m
    for m in (
        RobotModel(
            "UR3e", "UR3", 3, "e-Series",
            (0.15185, 0.0, 0.0, 0.13105, 0.08535, 0.0921),
            (0.0, -0.24355, -0.2132, 0.0, 0.0, 0.0),
            (180.0, 180.0, 180.0, 360.0, 360.0, 360.0), 3.0, "20203300001",
        ),
        RobotModel(
            "UR5e", "UR5", 1, "e-Series",
            (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996),
            (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0),
            (180.0, 180.0, 180.0, 180.0, 180.0, 180.0), 5.0, "20205500001",
        ),
        RobotModel(
            "UR10e", "UR10", 2, "e-Series",
            (0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655),
            (0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0),
            _E_SPEEDS, 12.5, "20201000001",
        ),
        RobotModel(
            "UR16e", "UR16", 4, "e-Series",
            (0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655),
            (0.0, -0.4784, -0.36, 0.0, 0.0, 0.0),
            _E_SPEEDS, 16.0, "20201600001",
        ),
        RobotModel(
            "UR10", "UR10", 2, "CB3",
            (0.1273, 0.0, 0.0, 0.163941, 0.1157, 0.0922),
            (0.0, -0.612, -0.5723, 0.0, 0.0, 0.0),
            _E_SPEEDS, 10.0, "2018100001",
        ),
    )
}  # fmt: skip

#: The arm of ``sdi fake ur`` and ``sdi sim`` unless ``--model`` says otherwise.
DEFAULT_MODEL = "UR10e"
#: The arm a fake on CB3 software (3.x) is when no model is named.
CB3_MODEL = "UR10"


def get_model(name: str) -> RobotModel:
    """The model called ``name`` (case-insensitive); ``KeyError`` naming the known ones."""
    for key, model in MODELS.items():
        if key.lower() == name.lower():
            return model
    raise KeyError(f"unknown UR model {name!r}: use one of {', '.join(MODELS)}")
