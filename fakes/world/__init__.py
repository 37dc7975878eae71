"""The world every device fake sees: the interface, and a simple kinematic implementation."""

from fakes.world.base import CellWorld, TaggedBody, WorldSnapshot
from fakes.world.kinematic import KinematicWorld, KinematicWorldParams

__all__ = ["CellWorld", "KinematicWorld", "KinematicWorldParams", "TaggedBody", "WorldSnapshot"]
