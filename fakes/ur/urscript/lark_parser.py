"""The lark (LALR) parse of the grammar: the reference the hand-written parser is tested against.

``syntax.parse`` is what the controller runs; this module keeps the original lark path, with
its postlexer and error mapping, as the oracle of ``tests/test_urscript_parser_parity.py``.
"""

from __future__ import annotations

from collections.abc import Iterator
from functools import cache
from importlib import resources

from lark import Lark, Token, Tree
from lark.exceptions import UnexpectedCharacters, UnexpectedInput, UnexpectedToken

from sdi_hw.fakes.ur.urscript.errors import CompileError

#: How a token with no visible text is named in a syntax error.
TOKEN_WORDS = {"$END": "end_of_file", "_NL": "end_of_line"}

#: Tokens that can end a value, and keywords that can only begin a statement: between the two
#: a statement has ended, even without a line break (``x = 0    global y = 1``).
ENDS_VALUE = frozenset({"NAME", "NUMBER", "STRING", "RPAR", "RSQB", "TRUE", "FALSE"})
ENDS_VALUE |= {"__ANON_0", "__ANON_1"}  # true, false
BEGINS_STATEMENT = frozenset(
    {"GLOBAL", "LOCAL", "IF", "WHILE", "RETURN", "DEF", "THREAD", "HALT", "BREAK", "PASS"}
    | {"CONTINUE", "JOIN", "KILL", "ENTER_CRITICAL", "EXIT_CRITICAL"}
)


class _LineBreaks:
    """Where a line break means nothing, and where a statement ends without one.

    A break right after ``=`` is dropped (the value may start on the next line), and a
    statement keyword right after a value starts a new statement. ur_rtde's control program
    needs both: ``global reg_offset_int = # int register offset`` with the ``0`` it injects
    on the next line, in front of the next ``global``; a controller runs it.
    """

    #: The contextual lexer must hand these over even where the parser would not take them.
    always_accept: tuple[str, ...] = ("_NL", *sorted(BEGINS_STATEMENT))

    def process(self, stream: Iterator[Token]) -> Iterator[Token]:
        prev = ""
        for tok in stream:
            kind = tok.type
            if kind == "_NL" and prev == "EQUAL":
                continue
            if kind in BEGINS_STATEMENT and prev in ENDS_VALUE:
                yield Token.new_borrow_pos("_NL", "", tok)
            yield tok
            prev = kind


@cache
def _lark() -> Lark:
    grammar = resources.files("sdi_hw.fakes.ur.urscript").joinpath("grammar.lark").read_text()
    return Lark(
        grammar,
        parser="lalr",
        propagate_positions=True,
        maybe_placeholders=True,
        postlex=_LineBreaks(),
    )


def lark_parse(text: str) -> Tree:
    """Text → parse tree with lark; a syntax error raises :class:`CompileError`."""
    if not text.endswith("\n"):
        text += "\n"
    try:
        return _lark().parse(text)
    except UnexpectedToken as exc:
        tok = exc.token
        word = TOKEN_WORDS.get(tok.type) or str(tok).strip() or tok.type
        line = exc.line if exc.line > 0 else text.count("\n")
        raise CompileError(f"syntax_error_on_line:{line}:{word}:", line, exc.column) from None
    except UnexpectedCharacters as exc:
        pos = exc.pos_in_stream
        word = text[pos] if pos is not None and pos < len(text) else "?"
        raise CompileError(
            f"syntax_error_on_line:{exc.line}:{word}:", exc.line, exc.column
        ) from None
    except UnexpectedInput as exc:  # pragma: no cover - other lark input errors
        raise CompileError(f"syntax_error_on_line:{exc.line}:?:", exc.line, exc.column) from None
