"""The MuJoCo world's contact and solver parameters, read from ``contact.toml`` beside this file.

The file holds the values and the reasons for them; this module only types and checks them so
a wrong value fails on load with the key named, not as a strange simulation.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal

import msgspec

from sdi_hw.config.load import convert
from sdi_hw.errors import ConfigError

Pos = Annotated[float, msgspec.Meta(gt=0)]
Unit = Annotated[float, msgspec.Meta(gt=0, lt=1)]


class _Strict(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    pass


class Option(_Strict, frozen=True):
    """MuJoCo ``<option>``: integration and solver."""

    timestep_s: Annotated[float, msgspec.Meta(gt=0, le=0.002)]
    integrator: Literal["Euler", "implicit", "implicitfast", "RK4"]
    cone: Literal["pyramidal", "elliptic"]
    impratio: Annotated[float, msgspec.Meta(ge=1)]
    solver: Literal["PGS", "CG", "Newton"]
    iterations: Annotated[int, msgspec.Meta(ge=1, le=1000)]
    tolerance: Pos
    noslip_iterations: Annotated[int, msgspec.Meta(ge=0, le=1000)]


class Contact(_Strict, frozen=True):
    """Default contact softness and margin."""

    solref: tuple[Pos, Pos]
    solimp: tuple[Unit, Unit, Pos]
    margin_m: Annotated[float, msgspec.Meta(ge=0, le=0.005)]


class Weld(_Strict, frozen=True):
    """The soft weld from the commanded flange (mocap) to the gripper."""

    solref: tuple[Pos, Pos]
    solimp: tuple[Unit, Unit, Pos]
    torquescale: Pos


class Fingers(_Strict, frozen=True):
    """The finger servo: stiffness, damping, inertia, force and speed limits."""

    kp_n_m: Pos
    kv_n_s_m: Pos
    armature_kg: Pos
    max_force_n: Pos
    default_speed_m_s: Pos
    min_speed_m_s: Pos
    max_speed_m_s: Pos
    pad_mass_kg: Pos


class Friction(_Strict, frozen=True):
    """Friction of surfaces the scenario does not name."""

    table: Pos
    holder: Pos
    palm: Pos
    part: Pos
    torsional: Annotated[float, msgspec.Meta(ge=0)]
    rolling: Annotated[float, msgspec.Meta(ge=0)]


class ContactParams(_Strict, frozen=True):
    """The whole ``contact.toml``."""

    option: Option
    contact: Contact
    weld: Weld
    fingers: Fingers
    friction: Friction

    def __post_init__(self) -> None:
        dt = self.option.timestep_s
        for key, ref in (
            ("contact.solref", self.contact.solref),
            ("weld.solref", self.weld.solref),
        ):
            if ref[0] < 2 * dt:
                raise ValueError(
                    f"key '{key}' = {list(ref)}: timeconst must be >= 2 * option.timestep_s "
                    f"= {2 * dt} (MuJoCo's stability rule)"
                )
        f = self.fingers
        if not f.min_speed_m_s <= f.default_speed_m_s <= f.max_speed_m_s:
            raise ValueError(
                f"key 'fingers.default_speed_m_s' = {f.default_speed_m_s}: must lie in "
                f"[min_speed_m_s, max_speed_m_s] = [{f.min_speed_m_s}, {f.max_speed_m_s}]"
            )


def load_contact_params(path: str | Path | None = None) -> ContactParams:
    """Load ``contact.toml`` (the packaged one unless ``path`` is given)."""
    if path is None:
        text = resources.files("sdi_hw.fakes.world").joinpath("contact.toml").read_text()
        source = "fakes/world/contact.toml"
    else:
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise ConfigError(f"cannot read contact file {path}: {exc.strerror}") from None
        source = str(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None
    try:
        return convert(data, ContactParams, source=source)
    except ValueError as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{source}: {exc}") from None
