"""The control protocol, version 1: one JSON object per line, each way (``docs/service.md``).

A request names its operation in ``op`` (a msgspec tagged union checks it and its fields);
it may carry ``v`` (the protocol version the client speaks) and an ``id`` the reply echoes.
A reply is ``{"reply": "ok", "op": …, "data": …}`` or ``{"reply": "error", "code": …,
"reason": …}``; after ``watch`` the service also sends ``{"reply": "update", "data": …}`` lines
on that connection. A line is at most ``MAX_LINE_BYTES`` long.
"""

from __future__ import annotations

from typing import Any, Literal

import msgspec

from sdi_hw.service.errors import ProtocolError

#: Bumped when a request or reply changes incompatibly.
PROTOCOL_VERSION = 1
#: Longest request line the service reads (bytes, newline included); a longer one is refused
#: and the connection closed (no way to find the next line boundary in between).
MAX_LINE_BYTES = 64 * 1024
#: Longest reply or update line a client reads (a status with the last runs is a few kB).
MAX_REPLY_BYTES = 4 * 1024 * 1024

#: ``code`` of an error reply.
MALFORMED = "malformed"  # not a JSON object on one line
UNKNOWN_OP = "unknown-op"  # ``op`` missing or not one of OPS
INVALID = "invalid"  # a field missing, unknown or of the wrong type or value
TOO_LONG = "too-long"  # longer than MAX_LINE_BYTES
VERSION = "version"  # ``v`` is not PROTOCOL_VERSION
REFUSED = "refused"  # valid, but the cell cannot do it now (the reason says what to do)
FAILED = "failed"  # the cell tried and failed (a device error: the reason names it)
BUSY = "busy"  # too many clients connected; the connection is closed
INTERNAL = "internal"  # the service failed to carry it out (a bug: see its log)
ERROR_CODES = (MALFORMED, UNKNOWN_OP, INVALID, TOO_LONG, VERSION, REFUSED, FAILED, BUSY, INTERNAL)

Auto = Literal["auto"]


class Overrides(msgspec.Struct, forbid_unknown_fields=True, omit_defaults=True, kw_only=True):
    """The scenario overrides ``sdi run`` takes (``sdi_hw.cli.scenario_args``), units in names;
    ``"auto"`` lets the planner choose δ0 / θ0."""

    length_mm: float | None = None
    thickness_mm: float | None = None
    delta0_mm: float | Auto | None = None
    theta0_deg: float | Auto | None = None
    eps1_deg: float | None = None
    eps2_deg: float | None = None
    mu_ab: float | None = None
    mu_a: float | None = None
    mu_b: float | None = None
    mu_g: float | None = None
    rho_mm: float | None = None
    max_opening_mm: float | None = None


class Request(msgspec.Struct, tag_field="op", forbid_unknown_fields=True, kw_only=True):
    """Fields every request may carry."""

    v: int = PROTOCOL_VERSION
    id: int | str | None = None


class StatusRequest(Request, tag="status"):
    """The service, the current run, the devices, the last runs."""


class Start(Request, tag="start"):
    """Start a run; ``scenario`` None is the cell's own (the cell file's, or ``--sim``'s)."""

    scenario: str | None = None
    overrides: Overrides = msgspec.field(default_factory=Overrides)


class Abort(Request, tag="abort"):
    """Stop the run now (the arm decelerates, the gripper holds)."""

    reason: str = "operator"


class Retry(Request, tag="retry"):
    """After an abort or a fault: resume where it is safe, else from the start."""


class Recover(Request, tag="recover"):
    """After a protective stop: unlock, restart the control program, check the arm is idle."""


class Watch(Request, tag="watch"):
    """Send an ``update`` line with the whole status on every change, on this connection."""


AnyRequest = StatusRequest | Start | Abort | Retry | Recover | Watch
OPS: tuple[str, ...] = tuple(
    str(t.__struct_config__.tag) for t in (StatusRequest, Start, Abort, Retry, Recover, Watch)
)


class Reply(msgspec.Struct, tag_field="reply", kw_only=True):
    v: int = PROTOCOL_VERSION
    id: int | str | None = None


class Ok(Reply, tag="ok"):
    op: str
    data: Any = None


class Error(Reply, tag="error"):
    code: str
    reason: str
    op: str | None = None


class Update(Reply, tag="update"):
    data: Any = None


AnyReply = Ok | Error | Update

_encoder = msgspec.json.Encoder()
_reply_decoder = msgspec.json.Decoder(AnyReply)


def encode(message: msgspec.Struct) -> bytes:
    """One line: the message's JSON and a newline."""
    return _encoder.encode(message) + b"\n"


def decode_request(line: bytes) -> AnyRequest:
    """One request line, or ``ProtocolError`` with the code and a reason that says what is
    wrong and what is expected. The ``op`` is looked at first, so an unknown one is named
    as such and not as a schema error."""
    try:
        obj = msgspec.json.decode(line)
    except msgspec.DecodeError as exc:
        raise ProtocolError(MALFORMED, f"not JSON ({exc}); send one JSON object per line") from None
    if not isinstance(obj, dict):
        raise ProtocolError(
            MALFORMED, f'expected a JSON object, got {type(obj).__name__}: send {{"op": …}}'
        )
    op, rid = obj.get("op"), obj.get("id")
    if not isinstance(rid, int | str) or isinstance(rid, bool):
        rid = None
    if not isinstance(op, str) or op not in OPS:
        what = 'no "op"' if op is None else f"unknown op {op!r}"
        raise ProtocolError(UNKNOWN_OP, f"{what}: the ops are {', '.join(OPS)}", rid=rid)
    v = obj.get("v", PROTOCOL_VERSION)
    if v != PROTOCOL_VERSION:
        raise ProtocolError(
            VERSION,
            f"this service speaks protocol {PROTOCOL_VERSION}, the request says {v!r}: "
            "use an `sdi` of the same sdi-hw version as the service",
            op=op,
            rid=rid,
        )
    try:
        return msgspec.convert(obj, AnyRequest)
    except msgspec.ValidationError as exc:
        raise ProtocolError(INVALID, f"{op}: {exc}", op=op, rid=rid) from None


def decode_reply(line: bytes) -> Ok | Error | Update:
    """One reply or update line (a client's side)."""
    try:
        return _reply_decoder.decode(line)
    except msgspec.DecodeError as exc:
        raise ProtocolError(
            MALFORMED, f"the service sent a line that is not a reply: {exc}"
        ) from None
