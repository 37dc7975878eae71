"""URScript runtime values: poses, printing, value-semantics copies."""

from __future__ import annotations


class Pose(list):
    """A pose value ``p[x, y, z, rx, ry, rz]`` (a list that remembers it is a pose)."""

    def __repr__(self) -> str:
        return "p[" + ", ".join(fmt(v) for v in self) + "]"


def fmt(v: object) -> str:
    """A value as ``textmsg`` / ``to_str`` print it."""
    if isinstance(v, bool):
        return "True" if v else "False"
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, Pose):
        return repr(v)
    if isinstance(v, list):
        return "[" + ", ".join(fmt(x) for x in v) + "]"
    return str(v)


def copy_value(v: object) -> object:
    """URScript lists and poses have value semantics: assignment copies them."""
    if isinstance(v, Pose):
        return Pose(copy_value(x) for x in v)
    if isinstance(v, list):
        return [copy_value(x) for x in v]
    return v
