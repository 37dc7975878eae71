"""Parse URScript text with the lark grammar and check names, as the controller compiles.

Errors come out as :class:`CompileError` carrying the line, column and the token text the
controller reports on the primary interface (``syntax_error_on_line:L:TOKEN:`` and
``compile_error_name_not_found:NAME:``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from importlib import resources

from lark import Lark, Token, Tree
from lark.exceptions import UnexpectedCharacters, UnexpectedInput, UnexpectedToken

from sdi_hw.fakes.ur.urscript.errors import CompileError

#: How a token with no visible text is named in a syntax error.
_TOKEN_WORDS = {"$END": "end_of_file", "_NL": "end_of_line"}


@cache
def _lark() -> Lark:
    grammar = resources.files("sdi_hw.fakes.ur.urscript").joinpath("grammar.lark").read_text()
    return Lark(grammar, parser="lalr", propagate_positions=True, maybe_placeholders=True)


def warm_up_parser() -> None:
    """Build the parser now (about 0.1 s), not while the first script waits for it."""
    _lark()


@dataclass
class Program:
    """A compiled script: its functions, threads, and what to run."""

    name: str
    functions: dict[str, Tree] = field(default_factory=dict)
    threads: dict[str, Tree] = field(default_factory=dict)
    #: The statements run as the program body (a def's body, or the bare top-level statements).
    body: list[Tree] = field(default_factory=list)
    secondary: bool = False


def parse(text: str) -> Tree:
    """Text → parse tree; a syntax error raises :class:`CompileError`."""
    if not text.endswith("\n"):
        text += "\n"
    try:
        return _lark().parse(text)
    except UnexpectedToken as exc:
        tok = exc.token
        word = _TOKEN_WORDS.get(tok.type) or str(tok).strip() or tok.type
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


def _collect(body: list[Tree], prog: Program) -> None:
    """Hoist every def and thread (at any depth) into the program's flat namespaces."""
    for node in body:
        if not isinstance(node, Tree):
            continue
        if node.data == "funcdef":
            prog.functions[str(node.children[0])] = node
            _collect(node.children[2].children, prog)
        elif node.data == "threaddef":
            prog.threads[str(node.children[0])] = node
            _collect(node.children[1].children, prog)
        else:
            for sub in node.iter_subtrees():
                if sub is not node and sub.data in ("funcdef", "threaddef"):
                    _collect([sub], prog)


def compile_program(text: str, known: frozenset[str] | set[str]) -> Program:
    """Parse ``text`` and check every called name against ``known`` built-ins and its defs."""
    tree = parse(text)
    # Rule names as plain ``str``: lark makes them ``Token``s, whose Python-level ``__eq__``
    # made every ``node.data == "..."`` of the interpreter's 500 Hz loop cost a function call.
    for sub in tree.iter_subtrees():
        sub.data = str(sub.data)
    items = [c for c in tree.children if isinstance(c, Tree)]
    defs = [c for c in items if c.data in ("funcdef", "secdef")]
    stmts = [c for c in items if c.data not in ("funcdef", "secdef", "threaddef")]
    if len(defs) == 1 and not stmts:
        main = defs[0]
        prog = Program(name=str(main.children[0]), secondary=main.data == "secdef")
        prog.body = list(main.children[2].children)
        _collect(prog.body, prog)
        for c in items:
            if c is not main:
                _collect([c], prog)
    else:
        prog = Program(name="<unnamed>")
        prog.body = stmts
        _collect(items, prog)
        for d in defs:
            prog.functions[str(d.children[0])] = d
    _check_names(tree, prog, known)
    return prog


def _check_names(tree: Tree, prog: Program, known: frozenset[str] | set[str]) -> None:
    for sub in tree.iter_subtrees_topdown():
        if sub.data == "call":
            name = sub.children[0]
            if str(name) not in known and str(name) not in prog.functions:
                raise _not_found(name)
        elif sub.data == "run_expr":
            name = sub.children[0]
            if str(name) not in prog.threads:
                raise _not_found(name)


def _not_found(name: Token) -> CompileError:
    return CompileError(f"compile_error_name_not_found:{name}:", name.line or 0, name.column or 0)
