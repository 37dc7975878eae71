"""The PolyScope versions the fake can claim, and what follows from one (build date, rate)."""

from __future__ import annotations

from sdi_hw.fakes.ur.errors import ModelError
from sdi_hw.fakes.ur.models import RobotModel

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
    try:
        parts = [int(p) for p in v.split(".")]
    except ValueError:
        raise ModelError(f"controller version {v!r}: use 5.x, 3.x or a.b.c.d") from None
    if len(parts) != 4:
        raise ModelError(f"controller version {v!r}: use 5.x, 3.x or a.b.c.d")
    return (parts[0], parts[1], parts[2], parts[3])


def build_date(version: Version) -> str:
    """The build date the dashboard's ``polyscopeVersion`` prints."""
    return BUILD_DATES.get(version[0], "Jan 01 2024")


def control_rate_hz(version: Version) -> float:
    """The controller cycle: 500 Hz on e-Series (5.x), 125 Hz on CB3 (3.x)."""
    return 500.0 if version[0] >= 5 else 125.0


def check_series(model: RobotModel, version: Version) -> None:
    """``ModelError`` unless ``version`` is software ``model`` runs (3.x CB3, 5.x e-Series)."""
    cb3 = version[0] < 5
    if cb3 != (model.series == "CB3"):
        v = ".".join(map(str, version))
        raise ModelError(
            f"a {model.name} ({model.series}) runs PolyScope {model.software}, not {v}"
        )


def has_feature(version: Version, cb3_since: Version | None, e_since: Version | None) -> bool:
    """Whether a controller of ``version`` has something added in ``cb3_since`` (on CB3) or
    ``e_since`` (on e-Series); ``None``: never on that series."""
    since = cb3_since if version[0] < 5 else e_since
    return since is not None and version >= since
