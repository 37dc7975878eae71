"""The world every device fake sees: the interface, and a simple kinematic implementation."""

from sdi_hw.fakes.world.base import CellWorld, TaggedBody, WorldSnapshot
from sdi_hw.fakes.world.kinematic import KinematicWorld, KinematicWorldParams

__all__ = ["CellWorld", "KinematicWorld", "KinematicWorldParams", "TaggedBody", "WorldSnapshot"]
