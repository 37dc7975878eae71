"""How one simulated cell differs from the nominal one: the draw of ``sdi trials``, as the
cell applies it (``SimCell(variation=...)``; ``sdi sim``'s variation options)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from sdi_hw.config import load_scenario
from sdi_hw.fakes.world.arm_error import ArmErrorSpec
from sdi_hw.fakes.world.scene import CellLayout

__all__ = ["Variation"]


@dataclass(frozen=True)
class Variation:
    """How one simulated cell differs from the nominal one (``sdi trials`` draws these).

    Sensing noise: the FT 300's Gaussian noise times ``ft_noise_scale`` and the webcam's
    sensor noise (grey levels). Positioning error: the part holder and the hole stand this far
    (mm, base x and y) from their nominal places (the camera finds them; nothing else is told).
    Friction: the world's mu_a, mu_b, mu_g are the scenario's times these factors (the planner
    keeps the nominal values, as it would with a real part). Off the plane: the arm's
    positioning error (``fakes.world.arm_error``: a constant offset, mm in base x, y, z, plus
    each move's own error within ± ``arm_move_mm``) and where the part sits in its holder's
    play (``scene.part_play``: fractions of the jaws' clearance across its thickness and in
    yaw), so that the fingers close on it off-centre and yawed.
    """

    ft_noise_scale: float = 1.0
    camera_noise: float = 1.0
    part_offset_mm: tuple[float, float] = (0.0, 0.0)
    hole_offset_mm: tuple[float, float] = (0.0, 0.0)
    friction_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    seed: int = 300
    arm_offset_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    arm_move_mm: float = 0.0
    part_play: tuple[float, float] = (0.0, 0.0)
    #: The hole's walls across the plane (None: as the scenario builds them).
    side_walls: bool | None = None

    def arm_error(self) -> ArmErrorSpec:
        offset = (
            self.arm_offset_mm[0] / 1e3,
            self.arm_offset_mm[1] / 1e3,
            self.arm_offset_mm[2] / 1e3,
        )
        return ArmErrorSpec(offset, self.arm_move_mm / 1e3, self.seed)

    def layout(self, base: CellLayout | None = None) -> CellLayout:
        lay = base or CellLayout()
        px, py = (v / 1000 for v in self.part_offset_mm)
        hx, hy = (v / 1000 for v in self.hole_offset_mm)
        home = lay.part_home
        return replace(
            lay,
            part_home=(home[0] + px, home[1] + py, home[2]),
            hole_corner_xy=(lay.hole_corner_xy[0] + hx, lay.hole_corner_xy[1] + hy),
            wall_corner=(lay.wall_corner[0], lay.wall_corner[1] + hy, lay.wall_corner[2]),
            part_play=self.part_play,
        )

    def world_scenario(self, name: str) -> Any:
        f = load_scenario(name).friction
        a, b, g = self.friction_scale
        over: dict[str, Any] = {
            "friction": {"mu_a": f.mu_a * a, "mu_b": f.mu_b * b, "mu_g": f.mu_g * g}
        }
        if self.side_walls is not None:
            over["hole"] = {"side_walls": self.side_walls}
        return load_scenario(name, over)
