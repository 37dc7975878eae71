"""The fake UR controller's errors: its model, kinematics, motion planning and RTDE decoding.

All four are bad input of some kind, so they stay ``ValueError``s. The URScript errors
(compile and runtime) live in :mod:`sdi_hw.fakes.ur.urscript.errors`.
"""

from __future__ import annotations


class IKError(ValueError):
    """No joint solution reaches the pose (out of reach or a singular wrist)."""


class MotionError(ValueError):
    """A motion that cannot be executed (unreachable pose, joint limit)."""


class RTDECodecError(ValueError):
    """A package that cannot be decoded: bad size, unknown type, wrong payload length."""


class ModelError(ValueError):
    """An arm the fake does not know, or a software version its series never ran (a CB3 UR10
    on 5.x, an e-Series arm on 3.x)."""
