"""Compare the hand-written URScript parser with the lark one (the oracle): trees, positions,
errors."""

from __future__ import annotations

from typing import Any

from lark import Token, Tree

from sdi_hw.fakes.ur.urscript import syntax
from sdi_hw.fakes.ur.urscript.errors import CompileError
from sdi_hw.fakes.ur.urscript.lark_parser import lark_parse


def _outcome(parse: Any, text: str) -> tuple[str, Any]:
    try:
        return "tree", parse(text)
    except CompileError as exc:
        return "error", (exc.text, exc.line, exc.column)


def _positions(node: Any) -> list[tuple]:
    """Every node's data and meta line/column, every token's type and position, in order."""
    out: list[tuple] = []
    stack = [node]
    while stack:
        n = stack.pop()
        if isinstance(n, Tree):
            m = n.meta
            out.append((str(n.data), m.empty, None if m.empty else (m.line, m.column)))
            stack.extend(reversed(n.children))
        elif isinstance(n, Token):
            out.append((n.type, str(n), n.line, n.column, n.start_pos, n.end_pos))
        else:
            out.append((n,))
    return out


def differences(text: str) -> str | None:
    """None when both parsers agree on ``text``, else what differs."""
    kind_a, a = _outcome(lark_parse, text)
    kind_b, b = _outcome(syntax.parse, text)
    if kind_a != kind_b:
        shown_a = a if kind_a == "error" else ""
        shown_b = b if kind_b == "error" else ""
        return f"lark: {kind_a} {shown_a}, new: {kind_b} {shown_b}"
    if kind_a == "error":
        return None if a == b else f"errors: lark {a}, new {b}"
    if a != b:
        return f"trees: lark {a}\nnew {b}"
    pa, pb = _positions(a), _positions(b)
    if pa != pb:
        diff = next(i for i, (x, y) in enumerate(zip(pa, pb, strict=False)) if x != y)
        return f"positions at {diff}: lark {pa[diff]}, new {pb[diff]}"
    return None
