"""Parse URScript text (``syntax.py``, the grammar of ``grammar.lark``) and check names, as the
controller compiles.

Errors come out as :class:`CompileError` carrying the line, column and the token text the
controller reports on the primary interface (``syntax_error_on_line:L:TOKEN:`` and
``compile_error_name_not_found:NAME:``).
"""

from __future__ import annotations

import gc
from dataclasses import dataclass, field
from typing import cast

from lark import Token, Tree

from sdi_hw.fakes.ur.urscript import syntax
from sdi_hw.fakes.ur.urscript.errors import CompileError


def warm_up_parser() -> None:
    """Get the parser ready now (its regular expressions), not while the first script waits."""
    parse("x = 0\n")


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
    """Text → parse tree; a syntax error raises :class:`CompileError`. The hand-written
    ``syntax`` parser: 4–6× lark's speed (``lark_parser``, its tests' oracle), the same trees."""
    return syntax.parse(text)


#: Tree levels a program may nest (blocks, expressions, operator chains). The interpreter
#: recurses per level, so deeper programs are refused at compile time; the real controller's
#: limit is not documented (unverified), this one is far above any program the project sends.
MAX_NESTING = 200
#: The largest integer literal: URScript ints are 32-bit.
INT_MAX = 2**31 - 1
_LOOP_WORDS = {"break_stmt": "break", "continue_stmt": "continue"}


def compile_program(text: str, known: frozenset[str] | set[str]) -> Program:
    """Parse ``text`` and check every called name against ``known`` built-ins and its defs.

    One pass over the tree (linear in its size) hoists every def and thread into the
    program's flat namespaces and checks nesting depth, loops around ``break``/``continue``
    and the range of integer literals; the names are checked after it.
    """
    tree = parse(text)
    items = [c for c in tree.children if isinstance(c, Tree)]
    defs = [c for c in items if c.data in ("funcdef", "secdef")]
    stmts = [c for c in items if c.data not in ("funcdef", "secdef", "threaddef")]
    main: Tree | None = None
    if len(defs) == 1 and not stmts:
        main = defs[0]
        prog = Program(name=str(main.children[0]), secondary=main.data == "secdef")
        prog.body = list(main.children[2].children)
    else:
        prog = Program(name="<unnamed>")
        prog.body = stmts
    collecting = gc.isenabled()
    gc.disable()  # the walk allocates a stack entry a node, no cycles
    try:
        calls = _walk(tree, prog, main)
    finally:
        if collecting:
            gc.enable()
    if main is None:
        for d in defs:
            prog.functions[str(d.children[0])] = d
    _check_names(calls, prog, known)
    return prog


def _walk(tree: Tree, prog: Program, main: Tree | None) -> list[Tree]:
    """Visit every node once: hoist defs and threads, check depth, loops and literals.

    Returns the ``call`` and ``run_expr`` nodes, whose names are checked once every def is
    known (a call may name a def further down).
    """
    calls: list[Tree] = []
    stack: list[tuple[Tree, int, bool]] = [(tree, 0, False)]
    while stack:
        node, depth, in_loop = stack.pop()
        # Rule names as plain ``str``: lark makes them ``Token``s, whose Python-level
        # ``__eq__`` made every ``node.data == "..."`` of the 500 Hz loop cost a call.
        node.data = d = str(node.data)
        if depth > MAX_NESTING:
            raise _error(node, f"compile_error_nesting_too_deep:{MAX_NESTING}:")
        if d == "funcdef" and node is not main:
            prog.functions[str(node.children[0])] = node
        elif d == "threaddef":
            prog.threads[str(node.children[0])] = node
        if d in ("funcdef", "secdef", "threaddef"):
            in_loop = False  # a loop around a def does not reach into its body
        elif d in _LOOP_WORDS and not in_loop:
            line = _line(node)
            raise _error(node, f"syntax_error_on_line:{line}:{_LOOP_WORDS[d]}:")
        elif d in ("call", "run_expr"):
            calls.append(node)
        elif d == "number":
            tok = str(node.children[0])
            is_int = not any(c in tok for c in ".eE")
            if is_int and (len(tok.lstrip("0")) > 10 or int(tok) > INT_MAX):
                raise _error(node, f"syntax_error_on_line:{_line(node)}:{tok}:")
        for i, child in enumerate(node.children):
            if isinstance(child, Tree):
                body_of_loop = d == "while_stmt" and i == 1
                stack.append((child, depth + 1, in_loop or body_of_loop))
    return calls


def _line(node: Tree) -> int:
    return 0 if node.meta.empty else node.meta.line


def _error(node: Tree, text: str) -> CompileError:
    meta = node.meta
    return CompileError(text, 0 if meta.empty else meta.line, 0 if meta.empty else meta.column)


def _check_names(calls: list[Tree], prog: Program, known: frozenset[str] | set[str]) -> None:
    # In source order, so the first unknown name is the one reported.
    for sub in sorted(calls, key=lambda n: (_line(n), 0 if n.meta.empty else n.meta.column)):
        name = cast(Token, sub.children[0])  # a call's and a run's first child is its NAME
        if sub.data == "call":
            if str(name) not in known and str(name) not in prog.functions:
                raise _not_found(name)
        elif str(name) not in prog.threads:
            raise _not_found(name)


def _not_found(name: Token) -> CompileError:
    return CompileError(f"compile_error_name_not_found:{name}:", name.line or 0, name.column or 0)
