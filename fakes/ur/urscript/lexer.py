"""URScript text → tokens with one compiled regex, as lark's lexer and postlexer give them.

The tokens are the grammar's (``grammar.lark``) with lark's type names. Three rules of lark's
contextual lexer and of the ``_LineBreaks`` postlexer are applied here, where they depend only
on the neighbouring tokens: a line break right after ``=`` is dropped; a statement keyword
right after a value-ending token is preceded by an (empty) ``_NL``; and a name right after a
value, where no name can stand, is cut at a keyword it begins with (``1 iffy`` is
``1`` ``if`` ``fy``, as lark lexes it). The rules that depend on the parser's state (a keyword
read as a name) are the parser's (``syntax.py``).
"""

from __future__ import annotations

import re
from typing import NamedTuple

_TOKEN_RE = re.compile(
    "|".join(
        [
            r"(?P<POSE_OPEN>p\[)",
            r"(?P<NAME>[A-Za-z_][A-Za-z0-9_]*)",
            r"(?P<NUMBER>(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?)",
            r"(?P<STRING>\"[^\"\n]*\"|'[^'\n]*')",
            r"(?P<COMMENT>#[^\n]*)",
            r"(?P<NL>(?:\r?\n)+)",
            r"(?P<WS>[ \t\f]+)",
            r"(?P<LINE_CONT>\\\r?\n)",
            r"(?P<COMP_OP>==|!=|<=|>=|<|>)",
            r"(?P<OP>[-+*/%=()\[\],:])",
            r"(?P<ERR>[\s\S])",
        ]
    )
)

#: The grammar's keywords, by lark's terminal name.
KEYWORDS = {
    "def": "DEF", "sec": "SEC", "thread": "THREAD", "end": "END", "local": "LOCAL",
    "global": "GLOBAL", "return": "RETURN", "break": "BREAK", "continue": "CONTINUE",
    "halt": "HALT", "pass": "PASS", "join": "JOIN", "kill": "KILL",
    "enter_critical": "ENTER_CRITICAL", "exit_critical": "EXIT_CRITICAL", "if": "IF",
    "elif": "ELIF", "else": "ELSE", "while": "WHILE", "or": "OR", "xor": "XOR", "and": "AND",
    "not": "NOT", "True": "TRUE", "False": "FALSE", "true": "__ANON_0", "false": "__ANON_1",
    "run": "RUN",
}  # fmt: skip
_OPS = {
    "-": "ADD_OP", "+": "ADD_OP", "*": "MUL_OP", "/": "MUL_OP", "%": "MUL_OP", "=": "EQUAL",
    "(": "LPAR", ")": "RPAR", "[": "LSQB", "]": "RSQB", ",": "COMMA", ":": "COLON",
}  # fmt: skip
ENDS_VALUE = frozenset({"NAME", "NUMBER", "STRING", "RPAR", "RSQB", "TRUE", "FALSE"})
ENDS_VALUE |= {"__ANON_0", "__ANON_1"}
BEGINS_STATEMENT = frozenset(
    {"GLOBAL", "LOCAL", "IF", "WHILE", "RETURN", "DEF", "THREAD", "HALT", "BREAK", "PASS"}
    | {"CONTINUE", "JOIN", "KILL", "ENTER_CRITICAL", "EXIT_CRITICAL"}
)
#: Keywords lark's lexer matches as a prefix of a name where no name can stand, in the order
#: it tries them (longest first): the always-accepted statement keywords, then the operators.
_ALWAYS_WORDS = sorted((w for w, k in KEYWORDS.items() if k in BEGINS_STATEMENT), key=len)[::-1]
_AFTER_VALUE_WORDS = sorted([*_ALWAYS_WORDS, "and", "xor", "or"], key=len)[::-1]
#: After these a name can only be a name (``def f``, ``local x``): no ``and``/``or``/``xor``.
_NAMING = frozenset({"DEF", "SEC", "THREAD", "LOCAL", "GLOBAL", "RUN"})
_ENDS_STATEMENT = frozenset({"END", "BREAK", "CONTINUE", "HALT", "PASS"})
_ENDS_STATEMENT |= {"ENTER_CRITICAL", "EXIT_CRITICAL"}


class Tokens(NamedTuple):
    """Parallel lists, one entry a token: lark type, text, offset, line, column."""

    kinds: list[str]
    values: list[str]
    starts: list[int]
    lines: list[int]
    columns: list[int]


def tokenize(text: str) -> Tokens:
    """All tokens of ``text``, then ``$END``; an unmatched character ends them as ``ERR``."""
    kinds: list[str] = []
    values: list[str] = []
    starts: list[int] = []
    lines: list[int] = []
    cols: list[int] = []
    line, line_start, prev, prev2 = 1, 0, "", ""
    kw = KEYWORDS.get
    op = _OPS.__getitem__
    pos = 0
    scan = _TOKEN_RE.finditer(text)
    while True:
        for m in scan:
            g = m.lastgroup
            if g == "WS" or g == "COMMENT":
                continue
            v = m.group()
            start = m.start()
            if g == "NAME":
                k = kw(v, "NAME")
                if k == "NAME" and (prev in ENDS_VALUE or prev in _ENDS_STATEMENT):
                    words = _AFTER_VALUE_WORDS
                    if prev2 in _NAMING or prev not in ENDS_VALUE:
                        words = _ALWAYS_WORDS
                    cut = next((w for w in words if v.startswith(w)), None)
                    if cut is not None:  # lex the keyword, then the rest afresh
                        k, v = KEYWORDS[cut], cut
                        pos = start + len(cut)
                        scan = _TOKEN_RE.finditer(text, pos)
                        _emit(
                            kinds, values, starts, lines, cols, prev, k, v, start, line, line_start
                        )
                        prev2, prev = prev, k
                        break
            elif g == "NL":
                if prev != "EQUAL":
                    kinds.append("_NL")
                    values.append(v)
                    starts.append(start)
                    lines.append(line)
                    cols.append(start - line_start + 1)
                    prev2, prev = prev, "_NL"
                line += v.count("\n")
                line_start = m.end()
                continue
            elif g == "LINE_CONT":
                line += 1
                line_start = m.end()
                continue
            elif g == "OP":
                k = op(v)
            elif g == "ERR":
                _emit(kinds, values, starts, lines, cols, prev, "ERR", v, start, line, line_start)
                return Tokens(kinds, values, starts, lines, cols)
            else:
                k = g  # type: ignore[assignment]
            if k in BEGINS_STATEMENT and prev in ENDS_VALUE:
                kinds.append("_NL")
                values.append("")
                starts.append(start)
                lines.append(line)
                cols.append(start - line_start + 1)
            kinds.append(k)
            values.append(v)
            starts.append(start)
            lines.append(line)
            cols.append(start - line_start + 1)
            prev2, prev = prev, k
        else:
            break
    # $END borrows the last token's position (lark: Token.new_borrow_pos).
    if kinds:
        kinds.append("$END")
        values.append("")
        starts.append(starts[-1])
        lines.append(lines[-1])
        cols.append(cols[-1])
    else:
        kinds.append("$END")
        values.append("")
        starts.append(0)
        lines.append(1)
        cols.append(1)
    return Tokens(kinds, values, starts, lines, cols)


def _emit(
    kinds: list[str],
    values: list[str],
    starts: list[int],
    lines: list[int],
    cols: list[int],
    prev: str,
    k: str,
    v: str,
    start: int,
    line: int,
    line_start: int,
) -> None:
    if k in BEGINS_STATEMENT and prev in ENDS_VALUE:
        kinds.append("_NL")
        values.append("")
        starts.append(start)
        lines.append(line)
        cols.append(start - line_start + 1)
    kinds.append(k)
    values.append(v)
    starts.append(start)
    lines.append(line)
    cols.append(start - line_start + 1)
