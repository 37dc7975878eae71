"""The run record's channels and their JSON schemas (Foxglove plots any numeric field)."""

from __future__ import annotations

from typing import Any

_NUM = {"type": "number"}
_NUMS = {"type": "array", "items": _NUM}


def _obj(props: dict[str, Any], required: list[str] | None = None) -> dict[str, Any]:
    out: dict[str, Any] = {"type": "object", "properties": props}
    if required:
        out["required"] = required
    return out


#: topic → (schema name, JSON schema)
CHANNELS: dict[str, tuple[str, dict[str, Any]]] = {
    "/executive/state": (
        "sdi.StateChange",
        _obj(
            {
                "from": {"type": "string"},
                "to": {"type": "string"},
                "trigger": {"type": "string"},
                "t_s": _NUM,
            },
            ["from", "to", "trigger"],
        ),
    ),
    "/ft300/wrench": (
        "sdi.Wrench",
        _obj({k: _NUM for k in ("t_s", "fx", "fy", "fz", "tx", "ty", "tz")}, ["fx", "fy", "fz"]),
    ),
    "/ur/tcp_pose": ("sdi.TcpPose", _obj({"t_s": _NUM, "pose": _NUMS}, ["pose"])),
    "/gripper/status": (
        "sdi.GripperStatus",
        _obj({"end": {"type": "string"}, "width_mm": _NUM, "object": {"type": "boolean"}}),
    ),
    "/commands": (
        "sdi.Command",
        _obj(
            {
                "device": {"type": "string"},
                "command": {"type": "string"},
                "args": {"type": "object"},
            },
            ["device", "command"],
        ),
    ),
    "/log": (
        "sdi.Log",
        _obj({"level": {"type": "string"}, "message": {"type": "string"}}, ["message"]),
    ),
    "/executive/segment": (
        "sdi.PathSegment",
        _obj({"primitive": {"type": "string"}, "t_s": _NUMS, "theta_deg": _NUMS, "psi_deg": _NUMS}),
    ),
    "/executive/plan": (
        "sdi.Plan",
        _obj({"theta_deg": _NUMS, "psi_deg": _NUMS, "primitive": {"type": "array"}}),
    ),
    "/executive/summary": ("sdi.RunSummary", _obj({"success": {"type": "boolean"}})),
}

#: Schema for a topic not listed above.
GENERIC: tuple[str, dict[str, Any]] = ("sdi.Json", {"type": "object"})
