"""URScript text: numbers, poses, lists and strings formatted exactly; nothing unchecked.

Every value that reaches a script goes through one of these functions. Numbers must be finite
and are written in positional notation with the shortest digits that round-trip (no exponent,
which URScript does not document). Strings are validated, not escaped: URScript has no escape
sequences, so anything that could close the literal or start a new line is refused
(``IllegalRequest``). Names (program, function, variable) must be identifiers.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from importlib import resources

import numpy as np

from sdi_hw.drivers.ur.errors import IllegalRequest

_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,30}$")
#: Printable ASCII without the quote and backslash.
_SAFE_STRING = re.compile(r"^[ !#-\[\]-~]*$")
MAX_STRING = 255
KEYWORDS = frozenset(
    "def end if elif else while for return thread run kill join global local sec and or not "
    "xor True False true false pass halt break continue enter_critical exit_critical".split()
)


def format_number(x: float | int) -> str:
    """A finite number in positional notation that parses back to exactly ``x``."""
    if isinstance(x, bool):
        raise IllegalRequest("a boolean is not a number here; use format_bool")
    if isinstance(x, (int, np.integer)):
        return format_int(x)
    xf = float(x)
    if not math.isfinite(xf):
        raise IllegalRequest(f"URScript has no literal for {xf!r}")
    if xf == 0.0:
        return "0.0"
    text = np.format_float_positional(xf, unique=True, trim="0")
    return text


def format_bool(b: bool) -> str:
    return "True" if b else "False"


def format_int(n: int) -> str:
    """A 32-bit integer (URScript's int range)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise IllegalRequest(f"an integer is required, got {n!r}")
    if not -(2**31) <= int(n) < 2**31:
        raise IllegalRequest(f"{n} does not fit a URScript int (32 bits)")
    return str(int(n))


def _numbers(values: Iterable[float], n: int | None, what: str) -> list[str]:
    vals = list(values)
    if n is not None and len(vals) != n:
        raise IllegalRequest(f"{what} needs {n} numbers, got {len(vals)}")
    return [format_number(float(v)) for v in vals]


def format_list(values: Iterable[float], n: int | None = None) -> str:
    """``[a, b, c]``."""
    return "[" + ", ".join(_numbers(values, n, "list")) + "]"


def format_pose(pose: Iterable[float]) -> str:
    """``p[x, y, z, rx, ry, rz]`` (metres, axis-angle radians)."""
    return "p[" + ", ".join(_numbers(pose, 6, "pose")) + "]"


def format_joints(q: Iterable[float]) -> str:
    """Six joint angles ``[q0, …, q5]`` (radians)."""
    return format_list(q, 6)


def format_string(text: str) -> str:
    """A double-quoted literal; refuses anything that could end it or the line."""
    if not isinstance(text, str):
        raise IllegalRequest(f"a string is required, got {type(text).__name__}")
    if len(text) > MAX_STRING:
        raise IllegalRequest(f"string of {len(text)} characters (limit {MAX_STRING})")
    if not _SAFE_STRING.fullmatch(text):
        bad = sorted({c for c in text if not _SAFE_STRING.fullmatch(c)})
        raise IllegalRequest(f"string contains characters URScript cannot hold safely: {bad!r}")
    return f'"{text}"'


def validate_name(name: str) -> str:
    """A URScript identifier (≤ 31 characters, not a keyword)."""
    if not isinstance(name, str) or not _IDENT.fullmatch(name) or name in KEYWORDS:
        raise IllegalRequest(f"{name!r} is not a valid URScript name")
    return name


def call(function: str, *args: str) -> str:
    """``function(arg, …)`` from already formatted arguments."""
    return f"{validate_name(function)}({', '.join(args)})"


def program(name: str, body_lines: Iterable[str]) -> str:
    """``def name():`` + indented lines + ``end`` + newline (the controller needs the newline)."""
    lines = [f"def {validate_name(name)}():"]
    for line in body_lines:
        if "\n" in line or "\r" in line:
            raise IllegalRequest("a program line may not contain a line break")
        if line.rstrip(" \t").endswith("\\"):
            raise IllegalRequest("a program line may not end in a backslash (a line continuation)")
        lines.append("  " + line)
    lines.append("end")
    return "\n".join(lines) + "\n"


def stop_program(decel: float, joint_space: bool = False) -> str:
    """The fallback stop: a program that replaces whatever runs and decelerates the TCP
    (``stopl``, m/s²) or the joints (``stopj``, rad/s²)."""
    return program("sdi_stop", [call("stopj" if joint_space else "stopl", format_number(decel))])


# --- the control program ------------------------------------------------------------------

CONTROL_PROGRAM_NAME = "sdi_control"
_GLOBAL_LINE = r"^(\s*global {name} = )(\S+)$"


def control_template() -> str:
    """The control program as shipped (``drivers/ur/control.script``)."""
    return resources.files("sdi_hw.drivers.ur").joinpath("control.script").read_text("utf-8")


def render_control_program(settings: Mapping[str, float | int], template: str | None = None) -> str:
    """The control program with the values of its ``global NAME = value`` settings replaced.

    Only the names already present are accepted; each value is formatted by this module.
    """
    text = control_template() if template is None else template
    for name, value in settings.items():
        pattern = re.compile(_GLOBAL_LINE.format(name=re.escape(validate_name(name))), re.M)
        literal = format_int(value) if isinstance(value, int) else format_number(value)

        def setting(m: re.Match[str], lit: str = literal) -> str:
            return m.group(1) + lit

        text, n = pattern.subn(setting, text, count=1)
        if n != 1:
            raise IllegalRequest(f"the control program has no setting {name!r}")
    if not text.endswith("\n"):
        text += "\n"
    return text
