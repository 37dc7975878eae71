"""The ``[executive]`` table of a cell file: overrides of the executive's tunables.

Every key is optional: a key left out keeps the executive's own value
(``sdi_hw.executive.options.CellOptions``, with the presets ``sdi run`` applies); a key set
must be in range, and an unknown key is refused, like everywhere else in the config. The core
does not import the executive, so the schema is here and ``sdi_hw.executive.options`` builds its
options from it (``tests/test_config.py`` keeps the two lists of names the same).

```toml
[executive]
retreat_mm = 30.0
vision_max_age_s = 4.0

[executive.expedited]   # the expedited profile (``variants.expedited``)
release_mm_s = 120.0
```
"""

from __future__ import annotations

from typing import Annotated

import msgspec

#: Lengths, speeds, forces and times that must be positive, and ones that may be 0 (off).
Pos = Annotated[float, msgspec.Meta(gt=0)]
NonNeg = Annotated[float, msgspec.Meta(ge=0)]


class _Table(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    pass


class ProfileTable(_Table, frozen=True, kw_only=True):
    """``[executive.expedited]``: the expedited profile (``sdi_hw.executive.options.Profile``)."""

    clearance_mm: Pos | None = None
    approach_offset_mm: NonNeg | None = None
    regrasp_chunk_s: Pos | None = None
    search_fast_mm_s: NonNeg | None = None
    search_margin_mm: NonNeg | None = None
    release_mm_s: Pos | None = None
    accel_factor: Annotated[float, msgspec.Meta(gt=0, le=4)] | None = None
    regrasp_continuous: bool | None = None


class ExecutiveTable(_Table, frozen=True, kw_only=True):
    """``[executive]``: the tunables (``sdi_hw.executive.options.CellOptions``; mm, s, N, deg)."""

    # the grasp
    edge_clearance_mm: Pos | None = None
    edge_search_extra_mm: NonNeg | None = None
    edge_retract_mm: NonNeg | None = None
    grasp_open_margin_mm: NonNeg | None = None
    grasp_force_n: Pos | None = None
    grasp_settle_s: NonNeg | None = None
    grip_speed_mm_s: Pos | None = None
    open_speed_mm_s: Pos | None = None
    lift_mm: NonNeg | None = None
    # the approach and contact G
    transit_mm: NonNeg | None = None
    clearance_mm: Pos | None = None
    approach_offset_mm: NonNeg | None = None
    contact_extra_mm: NonNeg | None = None
    search_fast_mm_s: NonNeg | None = None
    search_margin_mm: NonNeg | None = None
    relieve_mm_s: Pos | None = None
    relieve_max_mm: NonNeg | None = None
    # regrasp, tuck, release
    regrasp_force_n: Pos | None = None
    release_margin_mm: NonNeg | None = None
    retreat_mm: Pos | None = None
    push_press_mm: NonNeg | None = None
    #: Force mode's damping in a force push (``force_mode_set_damping``'s range).
    force_damping: Annotated[float, msgspec.Meta(ge=0, le=1)] | None = None
    tuck_open_tol_mm: NonNeg | None = None
    tuck_relief_mm: Pos | None = None
    tuck_relief_max_mm: NonNeg | None = None
    tuck_backoff_deg: NonNeg | None = None
    regrasp_chunk_s: Pos | None = None
    regrasp_continuous: bool | None = None
    follow_tol_mm: NonNeg | None = None
    # the camera and the sensor
    vision_timeout_s: Pos | None = None
    vision_max_age_s: Pos | None = None
    sensor_in_tool_rotvec: tuple[float, float, float] | None = None
    expedited: ProfileTable | None = None
