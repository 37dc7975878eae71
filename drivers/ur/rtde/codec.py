"""RTDE wire codec: every package type in both directions, pure functions over bytes.

Layout (spec §1): ``uint16 size`` (including the 3-byte header), ``uint8 type``, payload; all
big-endian. Protocol version 2 is the default; the version-1 layouts of TEXT_MESSAGE,
SETUP_OUTPUTS and the controller→client DATA_PACKAGE are supported where they differ.
No I/O and no clock here: the client (``client.py``) and any server sit on top.
"""

from __future__ import annotations

import enum
import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from sdi_hw.drivers.ur.errors import ProtocolError

HEADER = struct.Struct(">HB")
HEADER_SIZE = HEADER.size
MAX_PACKAGE_SIZE = 0xFFFF
#: The guide limits a recipe's name list to 2048 bytes.
MAX_NAMES_BYTES = 2048

PROTOCOL_V1 = 1
PROTOCOL_V2 = 2


class PackageType(enum.IntEnum):
    """The package type byte (an ASCII letter)."""

    REQUEST_PROTOCOL_VERSION = ord("V")
    GET_URCONTROL_VERSION = ord("v")
    TEXT_MESSAGE = ord("M")
    DATA_PACKAGE = ord("U")
    CONTROL_PACKAGE_SETUP_OUTPUTS = ord("O")
    CONTROL_PACKAGE_SETUP_INPUTS = ord("I")
    CONTROL_PACKAGE_START = ord("S")
    CONTROL_PACKAGE_PAUSE = ord("P")


class MessageLevel(enum.IntEnum):
    """TEXT_MESSAGE severity."""

    EXCEPTION = 0
    ERROR = 1
    WARNING = 2
    INFO = 3


#: RTDE type name → struct format (without the byte-order prefix).
TYPE_FORMATS: dict[str, str] = {
    "BOOL": "?",
    "UINT8": "B",
    "UINT32": "I",
    "UINT64": "Q",
    "INT32": "i",
    "DOUBLE": "d",
    "VECTOR3D": "3d",
    "VECTOR6D": "6d",
    "VECTOR6INT32": "6i",
    "VECTOR6UINT32": "6I",
}
#: How many values each type unpacks to (vectors become tuples).
TYPE_LENGTHS: dict[str, int] = {
    name: int(fmt[:-1]) if len(fmt) > 1 else 1 for name, fmt in TYPE_FORMATS.items()
}
NOT_FOUND = "NOT_FOUND"
IN_USE = "IN_USE"

Value = bool | int | float | tuple[float, ...] | tuple[int, ...]


# --- framing ------------------------------------------------------------------------------


def encode_package(ptype: int, payload: bytes = b"") -> bytes:
    """Header + payload."""
    size = HEADER_SIZE + len(payload)
    if size > MAX_PACKAGE_SIZE:
        raise ValueError(f"RTDE package of {size} bytes exceeds {MAX_PACKAGE_SIZE}")
    return HEADER.pack(size, ptype) + payload


class Framer:
    """Cut a byte stream into ``(type, payload)`` packages; keeps any partial tail.

    A size below the header size or an unknown type byte is a ``ProtocolError``: after that
    the stream cannot be trusted and the connection must be dropped.
    """

    def __init__(self) -> None:
        self._buf = bytearray()

    def feed(self, data: bytes) -> list[tuple[int, bytes]]:
        """Add bytes; return every complete package they finish."""
        self._buf += data
        out: list[tuple[int, bytes]] = []
        buf = self._buf
        pos = 0
        while len(buf) - pos >= HEADER_SIZE:
            size, ptype = HEADER.unpack_from(buf, pos)
            if size < HEADER_SIZE:
                raise ProtocolError(f"RTDE package size {size} is smaller than its header")
            if ptype not in _TYPES:
                raise ProtocolError(f"unknown RTDE package type 0x{ptype:02x} (size {size})")
            if len(buf) - pos < size:
                break
            out.append((ptype, bytes(buf[pos + HEADER_SIZE : pos + size])))
            pos += size
        if pos:
            del buf[:pos]
        return out

    @property
    def pending(self) -> int:
        """Bytes buffered towards the next package."""
        return len(self._buf)


_TYPES = frozenset(int(t) for t in PackageType)


def decode_package(data: bytes) -> tuple[int, bytes]:
    """Exactly one package (header included) → ``(type, payload)``."""
    if len(data) < HEADER_SIZE:
        raise ProtocolError(f"RTDE package of {len(data)} bytes is shorter than its header")
    size, ptype = HEADER.unpack_from(data)
    if size != len(data):
        raise ProtocolError(f"RTDE header says {size} bytes, package has {len(data)}")
    if ptype not in _TYPES:
        raise ProtocolError(f"unknown RTDE package type 0x{ptype:02x}")
    return ptype, data[HEADER_SIZE:]


def _expect_len(payload: bytes, n: int, what: str) -> None:
    if len(payload) != n:
        raise ProtocolError(f"{what}: expected {n} payload bytes, got {len(payload)}")


# --- protocol version (V) -----------------------------------------------------------------


def encode_protocol_version_request(version: int = PROTOCOL_V2) -> bytes:
    return encode_package(PackageType.REQUEST_PROTOCOL_VERSION, struct.pack(">H", version))


def decode_protocol_version_request(payload: bytes) -> int:
    _expect_len(payload, 2, "REQUEST_PROTOCOL_VERSION request")
    return struct.unpack(">H", payload)[0]


def encode_accepted_reply(ptype: int, accepted: bool) -> bytes:
    """The 1-byte ``accepted`` reply of V, S and P."""
    return encode_package(ptype, bytes([1 if accepted else 0]))


def decode_accepted_reply(payload: bytes, what: str = "reply") -> bool:
    _expect_len(payload, 1, what)
    if payload[0] not in (0, 1):
        raise ProtocolError(f"{what}: accepted byte must be 0 or 1, got {payload[0]}")
    return payload[0] == 1


# --- controller version (v) ---------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ControllerVersion:
    major: int
    minor: int
    bugfix: int
    build: int

    def __str__(self) -> str:
        return f"{self.major}.{self.minor}.{self.bugfix}.{self.build}"

    @property
    def max_frequency_hz(self) -> float:
        """125 Hz on CB3 (3.x), 500 Hz on e-Series (5.x and later)."""
        return 125.0 if self.major <= 3 else 500.0


_VERSION = struct.Struct(">IIII")


def encode_controller_version_request() -> bytes:
    return encode_package(PackageType.GET_URCONTROL_VERSION)


def encode_controller_version_reply(version: ControllerVersion) -> bytes:
    return encode_package(
        PackageType.GET_URCONTROL_VERSION,
        _VERSION.pack(version.major, version.minor, version.bugfix, version.build),
    )


def decode_controller_version_reply(payload: bytes) -> ControllerVersion:
    _expect_len(payload, _VERSION.size, "GET_URCONTROL_VERSION reply")
    return ControllerVersion(*_VERSION.unpack(payload))


# --- text message (M) ---------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class TextMessage:
    message: str
    source: str = ""
    level: int = MessageLevel.INFO


def _short_bytes(text: str, what: str) -> bytes:
    raw = text.encode("utf-8")
    if len(raw) > 255:
        raise ValueError(f"{what} is {len(raw)} bytes; a v2 text message allows 255")
    return raw


def encode_text_message(msg: TextMessage, protocol: int = PROTOCOL_V2) -> bytes:
    if protocol == PROTOCOL_V1:
        return encode_package(
            PackageType.TEXT_MESSAGE, bytes([msg.level]) + msg.message.encode("utf-8")
        )
    m = _short_bytes(msg.message, "message")
    s = _short_bytes(msg.source, "source")
    payload = bytes([len(m)]) + m + bytes([len(s)]) + s + bytes([msg.level])
    return encode_package(PackageType.TEXT_MESSAGE, payload)


def decode_text_message(payload: bytes, protocol: int = PROTOCOL_V2) -> TextMessage:
    if protocol == PROTOCOL_V1:
        if not payload:
            raise ProtocolError("v1 TEXT_MESSAGE without a level byte")
        return TextMessage(payload[1:].decode("utf-8", "replace"), "", payload[0])
    try:
        n = payload[0]
        msg = payload[1 : 1 + n]
        s = payload[1 + n]
        src = payload[2 + n : 2 + n + s]
        level = payload[2 + n + s]
    except IndexError:
        raise ProtocolError(f"truncated v2 TEXT_MESSAGE ({len(payload)} bytes)") from None
    if len(msg) != n or len(src) != s or len(payload) != 3 + n + s:
        raise ProtocolError(f"malformed v2 TEXT_MESSAGE ({len(payload)} bytes)")
    return TextMessage(msg.decode("utf-8", "replace"), src.decode("utf-8", "replace"), level)


# --- recipes ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Recipe:
    """An agreed list of variables with their types and the compiled struct to pack them."""

    recipe_id: int
    names: tuple[str, ...]
    types: tuple[str, ...]
    _struct: struct.Struct = field(init=False, repr=False, compare=False)
    _lengths: tuple[int, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(self.names) != len(self.types):
            raise ValueError(f"{len(self.names)} names but {len(self.types)} types")
        unknown = [t for t in self.types if t not in TYPE_FORMATS]
        if unknown:
            raise ValueError(f"recipe has types without a wire format: {unknown}")
        fmt = ">" + "".join(TYPE_FORMATS[t] for t in self.types)
        object.__setattr__(self, "_struct", struct.Struct(fmt))
        object.__setattr__(self, "_lengths", tuple(TYPE_LENGTHS[t] for t in self.types))

    @property
    def size(self) -> int:
        """Bytes of field data (without header and recipe id)."""
        return self._struct.size

    def pack(self, values: Sequence[Value]) -> bytes:
        if len(values) != len(self.names):
            raise ValueError(f"recipe {self.recipe_id} takes {len(self.names)} values")
        flat: list[Any] = []
        for v, n in zip(values, self._lengths, strict=True):
            if n == 1:
                flat.append(v)
            else:
                seq = list(v)  # type: ignore[arg-type]
                if len(seq) != n:
                    raise ValueError(f"a vector of {n} expected, got {len(seq)}")
                flat.extend(seq)
        try:
            return self._struct.pack(*flat)
        except struct.error as exc:
            raise ValueError(f"recipe {self.recipe_id}: {exc}") from None

    def unpack(self, data: bytes) -> tuple[Value, ...]:
        if len(data) != self._struct.size:
            raise ProtocolError(
                f"data for recipe {self.recipe_id} is {len(data)} bytes, expected "
                f"{self._struct.size}"
            )
        flat = self._struct.unpack(data)
        out: list[Value] = []
        i = 0
        for n in self._lengths:
            if n == 1:
                out.append(flat[i])
            else:
                out.append(tuple(flat[i : i + n]))
            i += n
        return tuple(out)


def _names_bytes(names: Iterable[str]) -> bytes:
    names = list(names)
    for n in names:
        if not n or "," in n or not n.isascii():
            raise ValueError(f"invalid RTDE variable name {n!r}")
    raw = ",".join(names).encode("ascii")
    if len(raw) > MAX_NAMES_BYTES:
        raise ValueError(f"RTDE name list is {len(raw)} bytes; the limit is {MAX_NAMES_BYTES}")
    return raw


def _split_names(raw: bytes) -> tuple[str, ...]:
    """Comma-separated list; the empty last token (ur_rtde's trailing comma) is dropped."""
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError:
        raise ProtocolError("RTDE name or type list is not ASCII") from None
    parts = text.split(",")
    if parts and parts[-1] == "":
        parts.pop()
    return tuple(p.strip() for p in parts)


# --- setup outputs (O) --------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SetupOutputsRequest:
    names: tuple[str, ...]
    frequency_hz: float = 0.0  # only on the wire in protocol 2


@dataclass(frozen=True, slots=True)
class SetupReply:
    """Reply to O or I: a recipe id (0 in the v1 O reply, which has none) and type names."""

    recipe_id: int
    types: tuple[str, ...]

    def missing(self, names: Sequence[str], marker: str) -> list[str]:
        """Names answered with ``marker`` (``NOT_FOUND`` or ``IN_USE``)."""
        return [n for n, t in zip(names, self.types, strict=False) if t == marker]


def encode_setup_outputs_request(
    names: Sequence[str], frequency_hz: float, protocol: int = PROTOCOL_V2
) -> bytes:
    raw = _names_bytes(names)
    if protocol == PROTOCOL_V1:
        return encode_package(PackageType.CONTROL_PACKAGE_SETUP_OUTPUTS, raw)
    return encode_package(
        PackageType.CONTROL_PACKAGE_SETUP_OUTPUTS, struct.pack(">d", frequency_hz) + raw
    )


def decode_setup_outputs_request(
    payload: bytes, protocol: int = PROTOCOL_V2
) -> SetupOutputsRequest:
    if protocol == PROTOCOL_V1:
        return SetupOutputsRequest(_split_names(payload))
    if len(payload) < 8:
        raise ProtocolError("SETUP_OUTPUTS request shorter than its frequency field")
    (freq,) = struct.unpack_from(">d", payload)
    return SetupOutputsRequest(_split_names(payload[8:]), freq)


def encode_setup_outputs_reply(reply: SetupReply, protocol: int = PROTOCOL_V2) -> bytes:
    raw = ",".join(reply.types).encode("ascii")
    if protocol == PROTOCOL_V1:
        return encode_package(PackageType.CONTROL_PACKAGE_SETUP_OUTPUTS, raw)
    return encode_package(PackageType.CONTROL_PACKAGE_SETUP_OUTPUTS, bytes([reply.recipe_id]) + raw)


def decode_setup_outputs_reply(payload: bytes, protocol: int = PROTOCOL_V2) -> SetupReply:
    if protocol == PROTOCOL_V1:
        return SetupReply(0, _split_names(payload))
    if not payload:
        raise ProtocolError("empty SETUP_OUTPUTS reply")
    return SetupReply(payload[0], _split_names(payload[1:]))


# --- setup inputs (I) ---------------------------------------------------------------------


def encode_setup_inputs_request(names: Sequence[str]) -> bytes:
    return encode_package(PackageType.CONTROL_PACKAGE_SETUP_INPUTS, _names_bytes(names))


def decode_setup_inputs_request(payload: bytes) -> tuple[str, ...]:
    return _split_names(payload)


def encode_setup_inputs_reply(reply: SetupReply) -> bytes:
    raw = ",".join(reply.types).encode("ascii")
    return encode_package(PackageType.CONTROL_PACKAGE_SETUP_INPUTS, bytes([reply.recipe_id]) + raw)


def decode_setup_inputs_reply(payload: bytes) -> SetupReply:
    if not payload:
        raise ProtocolError("empty SETUP_INPUTS reply")
    return SetupReply(payload[0], _split_names(payload[1:]))


# --- start (S) / pause (P) ----------------------------------------------------------------


def encode_start_request() -> bytes:
    return encode_package(PackageType.CONTROL_PACKAGE_START)


def encode_pause_request() -> bytes:
    return encode_package(PackageType.CONTROL_PACKAGE_PAUSE)


# --- data package (U) ---------------------------------------------------------------------


def encode_data_package(recipe: Recipe, values: Sequence[Value], with_id: bool = True) -> bytes:
    """A data package; ``with_id=False`` only for controller→client in protocol 1."""
    body = recipe.pack(values)
    if with_id:
        body = bytes([recipe.recipe_id]) + body
    return encode_package(PackageType.DATA_PACKAGE, body)


def data_package_recipe_id(payload: bytes) -> int:
    """The recipe id byte of a (v2 or client→controller) data package."""
    if not payload:
        raise ProtocolError("empty DATA_PACKAGE")
    return payload[0]


def decode_data_package(payload: bytes, recipe: Recipe, with_id: bool = True) -> tuple[Value, ...]:
    """Field values of one data package, checked against the recipe's id and length."""
    if with_id:
        rid = data_package_recipe_id(payload)
        if rid != recipe.recipe_id:
            raise ProtocolError(f"DATA_PACKAGE for recipe {rid}, expected {recipe.recipe_id}")
        payload = payload[1:]
    return recipe.unpack(payload)
