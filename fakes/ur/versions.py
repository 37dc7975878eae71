"""The PolyScope versions the fake can claim, and what follows from one (build date, rate)."""

from __future__ import annotations

Version = tuple[int, int, int, int]

VERSIONS: dict[str, Version] = {
    "5.x": (5, 11, 1, 108318),
    "3.x": (3, 15, 7, 106331),
}
BUILD_DATES = {5: "Dec 06 2021", 3: "Sep 20 2021"}


def parse_version(v: str | Version) -> Version:
    """``"5.x"``, ``"3.x"``, ``"a.b.c.d"`` or a 4-tuple → the 4-tuple."""
    if isinstance(v, tuple):
        return v
    if v in VERSIONS:
        return VERSIONS[v]
    parts = [int(p) for p in v.split(".")]
    if len(parts) != 4:
        raise ValueError(f"controller version {v!r}: use 5.x, 3.x or a.b.c.d")
    return (parts[0], parts[1], parts[2], parts[3])


def build_date(version: Version) -> str:
    """The build date the dashboard's ``polyscopeVersion`` prints."""
    return BUILD_DATES.get(version[0], "Jan 01 2024")


def control_rate_hz(version: Version) -> float:
    """The controller cycle: 500 Hz on e-Series (5.x), 125 Hz on CB3 (3.x)."""
    return 500.0 if version[0] >= 5 else 125.0
