"""Errors of the simulated world and of driving it directly (all ``SdiError``)."""

from __future__ import annotations

from sdi_hw.errors import SdiError


class WorldError(SdiError):
    """The physics world was asked something it cannot do (bad input, wrong mode)."""


class WorldInputError(WorldError, ValueError):
    """A commanded pose or opening is malformed (wrong shape, not finite, not a rotation)."""


class WorldUnstable(WorldError):
    """MuJoCo reported a numerical blow-up (bad accelerations) and reset the simulation."""


class DriveError(SdiError, RuntimeError):
    """A guarded move of :mod:`sdi_hw.fakes.world.drive` found no contact, or a move could not
    finish (the driving went wrong, not the world)."""
