"""RTDE package packing and unpacking for the fake controller (pure functions over bytes).

Written from the wire reference (spec §1): a 3-byte header (``uint16`` size including the
header, ``uint8`` type letter), big-endian payloads. The fake never imports the driver's codec.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from sdi_hw.fakes.ur.errors import RTDECodecError

HEADER = struct.Struct(">HB")
HEADER_SIZE = HEADER.size
MAX_PACKAGE = 0xFFFF

REQUEST_PROTOCOL_VERSION = ord("V")
GET_URCONTROL_VERSION = ord("v")
TEXT_MESSAGE = ord("M")
DATA_PACKAGE = ord("U")
SETUP_OUTPUTS = ord("O")
SETUP_INPUTS = ord("I")
START = ord("S")
PAUSE = ord("P")

PACKAGE_TYPES = frozenset(
    {
        REQUEST_PROTOCOL_VERSION,
        GET_URCONTROL_VERSION,
        TEXT_MESSAGE,
        DATA_PACKAGE,
        SETUP_OUTPUTS,
        SETUP_INPUTS,
        START,
        PAUSE,
    }
)

#: RTDE type name → struct format (without byte order) of one value.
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

#: Text message levels (spec §1.3).
EXCEPTION, ERROR, WARNING, INFO = 0, 1, 2, 3


@dataclass(frozen=True)
class Package:
    """One RTDE package: its type letter (as an int) and its payload bytes."""

    type: int
    payload: bytes


def pack(ptype: int, payload: bytes = b"") -> bytes:
    """Frame ``payload`` as one RTDE package of type ``ptype``."""
    size = HEADER_SIZE + len(payload)
    if size > MAX_PACKAGE:
        raise RTDECodecError(f"package of {size} bytes exceeds the 16-bit size field")
    return HEADER.pack(size, ptype) + payload


class PackageReader:
    """Cuts a TCP byte stream into packages (several per read, or one split over reads)."""

    def __init__(self) -> None:
        self._buf = bytearray()

    def feed(self, data: bytes) -> list[Package]:
        """Add received bytes; return every complete package. Raises on a broken header."""
        self._buf += data
        out: list[Package] = []
        while len(self._buf) >= HEADER_SIZE:
            size, ptype = HEADER.unpack_from(self._buf)
            if size < HEADER_SIZE:
                raise RTDECodecError(f"package size {size} is smaller than the 3-byte header")
            if ptype not in PACKAGE_TYPES:
                raise RTDECodecError(f"unknown package type {ptype} ({chr(ptype)!r})")
            if len(self._buf) < size:
                break
            out.append(Package(ptype, bytes(self._buf[HEADER_SIZE:size])))
            del self._buf[:size]
        return out


def recipe_struct(types: Sequence[str]) -> struct.Struct:
    """The big-endian struct for a recipe's field types, in order."""
    return struct.Struct(">" + "".join(TYPE_FORMATS[t] for t in types))


def flatten(types: Sequence[str], values: Sequence[Any]) -> list[Any]:
    """Recipe values (scalars and vectors) → the flat list ``struct.pack`` takes."""
    flat: list[Any] = []
    for t, v in zip(types, values, strict=True):
        if t.startswith("VECTOR"):
            flat.extend(v)
        else:
            flat.append(v)
    return flat


def unflatten(types: Sequence[str], flat: Sequence[Any]) -> list[Any]:
    """The flat tuple from ``struct.unpack`` → one value per recipe field."""
    out: list[Any] = []
    i = 0
    for t in types:
        n = 6 if t.startswith("VECTOR6") else 3 if t == "VECTOR3D" else 0
        if n:
            out.append(list(flat[i : i + n]))
            i += n
        else:
            out.append(flat[i])
            i += 1
    return out


# --- payloads -----------------------------------------------------------------------------


def decode_protocol_request(payload: bytes) -> int:
    if len(payload) != 2:
        raise RTDECodecError(f"protocol version request needs 2 bytes, got {len(payload)}")
    return struct.unpack(">H", payload)[0]


def encode_accepted(ptype: int, accepted: bool) -> bytes:
    return pack(ptype, bytes([1 if accepted else 0]))


def encode_version(major: int, minor: int, bugfix: int, build: int) -> bytes:
    return pack(GET_URCONTROL_VERSION, struct.pack(">IIII", major, minor, bugfix, build))


def decode_setup_outputs(payload: bytes, protocol: int) -> tuple[float | None, list[str]]:
    """``O`` request → (frequency or None for protocol 1, variable names)."""
    freq: float | None = None
    if protocol >= 2:
        if len(payload) < 8:
            raise RTDECodecError("output setup needs an 8-byte frequency in protocol 2")
        freq = struct.unpack_from(">d", payload)[0]
        payload = payload[8:]
    return freq, split_names(payload)


def split_names(payload: bytes) -> list[str]:
    """Comma-separated names; an empty last token (ur_rtde's trailing comma) is dropped."""
    try:
        text = payload.decode("ascii")
    except UnicodeDecodeError as exc:
        raise RTDECodecError(f"variable names are not ASCII: {exc}") from None
    names = [n.strip() for n in text.split(",")]
    while names and names[-1] == "":
        names.pop()
    return names


def encode_setup_reply(ptype: int, recipe_id: int | None, types: Sequence[str]) -> bytes:
    """``O``/``I`` reply: recipe id byte (absent for protocol-1 outputs) + type names."""
    body = ",".join(types).encode("ascii")
    head = b"" if recipe_id is None else bytes([recipe_id])
    return pack(ptype, head + body)


def encode_text_message(text: str, level: int, source: str, protocol: int) -> bytes:
    """``M`` package in the layout of the negotiated protocol version (spec §1.3)."""
    msg = text.encode("utf-8")[:255]
    if protocol >= 2:
        src = source.encode("utf-8")[:255]
        return pack(
            TEXT_MESSAGE, bytes([len(msg)]) + msg + bytes([len(src)]) + src + bytes([level])
        )
    return pack(TEXT_MESSAGE, bytes([level]) + msg)


def decode_text_message(payload: bytes, protocol: int) -> tuple[str, str, int]:
    """``M`` payload → (message, source, level)."""
    if protocol >= 2:
        if not payload:
            raise RTDECodecError("empty text message")
        n = payload[0]
        msg = payload[1 : 1 + n]
        rest = payload[1 + n :]
        if len(msg) != n or not rest:
            raise RTDECodecError("truncated text message")
        m = rest[0]
        src = rest[1 : 1 + m]
        tail = rest[1 + m :]
        if len(src) != m or len(tail) != 1:
            raise RTDECodecError("truncated text message")
        return msg.decode("utf-8", "replace"), src.decode("utf-8", "replace"), tail[0]
    if not payload:
        raise RTDECodecError("empty text message")
    return payload[1:].decode("utf-8", "replace"), "", payload[0]


def encode_data(recipe_id: int | None, st: struct.Struct, flat: Sequence[Any]) -> bytes:
    """``U`` package: recipe id (protocol 2) + packed fields."""
    head = b"" if recipe_id is None else bytes([recipe_id])
    return pack(DATA_PACKAGE, head + st.pack(*flat))
