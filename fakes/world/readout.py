"""What the fakes read out of MuJoCo's ``MjData`` after a step: the wrench at the FT 300's
sensor site, the tool's and the part's poses, the touching geom pairs and the contact forces
on the part. Ids are looked up once, by the names ``scene.py`` gives the bodies, geoms and
sensors."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from sdi_hw.fakes.world.base import Array
from sdi_hw.fakes.world.scene import Scene


class Readout:
    """Reads one model's data (the stepping thread's, or the caller's in manual mode)."""

    def __init__(self, model: Any, scene: Scene) -> None:
        m = self.model = model
        name = mujoco.mj_name2id
        self._b_tool = name(m, mujoco.mjtObj.mjOBJ_BODY, "tool")
        self._b_part = name(m, mujoco.mjtObj.mjOBJ_BODY, "part")
        self._g_part = name(m, mujoco.mjtObj.mjOBJ_GEOM, "part")
        self._t_body_part = np.linalg.inv(scene.t_part_body)
        self._s_force = int(m.sensor_adr[name(m, mujoco.mjtObj.mjOBJ_SENSOR, "ft_force")])
        self._s_torque = int(m.sensor_adr[name(m, mujoco.mjtObj.mjOBJ_SENSOR, "ft_torque")])
        self._geom_names = [
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, i) for i in range(m.ngeom)
        ]

    def wrench(self, d: Any) -> Array:
        """[Fx, Fy, Fz, Mx, My, Mz] the tool puts on the sensor (the sensors read the reverse)."""
        return -np.concatenate(
            [
                d.sensordata[self._s_force : self._s_force + 3],
                d.sensordata[self._s_torque : self._s_torque + 3],
            ]
        )

    def tool(self, d: Any) -> Array:
        """Where the physics has the flange (the tool body)."""
        tool = np.eye(4)
        tool[:3, :3] = d.xmat[self._b_tool].reshape(3, 3)
        tool[:3, 3] = d.xpos[self._b_tool]
        return tool

    def part(self, d: Any) -> Array:
        """The part frame (lower tip centre) from its body's (at its centre: see scene.py)."""
        body = np.eye(4)
        body[:3, :3] = d.xmat[self._b_part].reshape(3, 3)
        body[:3, 3] = d.xpos[self._b_part]
        return body @ self._t_body_part

    def touching(self, d: Any) -> Array:
        """The geom pairs in contact (penetrating or touching), one row each."""
        ncon = d.ncon
        pairs = np.array(d.contact.geom[:ncon], dtype=int).reshape(-1, 2)
        dist = np.array(d.contact.dist[:ncon])
        return pairs[dist <= 0.0]

    def part_forces(self, d: Any) -> dict[str, Array]:
        """The summed contact force (base frame, N) on the part per other geom."""
        m = self.model
        out: dict[str, Array] = {}
        f6 = np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            if c.dist > 0 or self._g_part not in (c.geom1, c.geom2):
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            # Contact frame rows: normal first; the force acts on geom2 along +normal... the
            # force on geom1 is the opposite. We report the force on the part.
            f = c.frame.reshape(3, 3).T @ f6[:3]
            other = c.geom2 if c.geom1 == self._g_part else c.geom1
            sign = -1.0 if c.geom1 == self._g_part else 1.0
            key = self._geom_names[other] or str(other)
            out[key] = out.get(key, np.zeros(3)) + sign * f
        return out

    def pair_names(self, pairs: Array) -> list[str]:
        """``"a-b"`` for each touching pair (geom names, sorted; ids where a geom has none)."""
        names = set()
        for g1, g2 in pairs:
            a, b = sorted((self._geom_names[g1] or str(g1), self._geom_names[g2] or str(g2)))
            names.add(f"{a}-{b}")
        return sorted(names)
