"""Tokens → the parse tree lark's LALR parser builds, by recursive descent (4–6× faster at 1 MB).

The trees are the ones ``lark_parser.lark_parse`` gives (same ``Tree`` data and children, the
``None`` placeholders of ``maybe_placeholders``, ``Token`` types and positions, and the
``meta.line``/``meta.column`` of ``propagate_positions``), so the interpreter runs them as
before; syntax errors name the same line, column and token. Expressions are parsed by
precedence climbing; left-associative chains and unary prefixes are loops, so only brackets
and blocks recurse, and past ``MAX_DEPTH`` of those the program is refused as too deep.

Where lark's contextual lexer reads a keyword as a name depends on its LALR state; the
statement-start rules below (``_stmt_word``) follow what it does for each position.
"""

from __future__ import annotations

import gc
import sys
from typing import Any

from lark import Tree

from sdi_hw.fakes.ur.urscript.lexer import BEGINS_STATEMENT, tokenize
from sdi_hw.fakes.ur.urscript.syntax_expr import MAX_DEPTH, ExprParser, tree

_SIMPLE = {
    "BREAK": "break_stmt", "CONTINUE": "continue_stmt", "HALT": "halt_stmt",
    "PASS": "pass_stmt", "ENTER_CRITICAL": "critical_stmt", "EXIT_CRITICAL": "critical_stmt",
}  # fmt: skip


def parse(text: str) -> Tree:
    """Text → parse tree; a syntax error raises :class:`CompileError`."""
    if not text.endswith("\n"):
        text += "\n"
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old, 4 * MAX_DEPTH + 2000))
    # A parse only allocates (no cycles): the collector's passes over the growing tree made
    # 1 MB cost 3x what 100 KB x 10 does.
    collecting = gc.isenabled()
    gc.disable()
    try:
        return _Parser(tokenize(text)).start()
    finally:
        sys.setrecursionlimit(old)
        if collecting:
            gc.enable()


class _Parser(ExprParser):
    """One parse: the blocks and statements (expressions: ``ExprParser``)."""

    # --- blocks -----------------------------------------------------------------------

    def start(self) -> Tree:
        k = self.k
        items: list[Any] = []
        first: tuple[int, int] | None = None
        while True:
            i = self.i
            kind = k[i]
            if kind == "_NL":
                if first is None:
                    first = (self.ln[i], self.col[i])
                self.i = i + 1
                continue
            if kind == "$END":
                break
            if kind == "ERR":
                raise self.fail(i)
            if kind == "DEF" or kind == "SEC":
                node, pos = self.funcdef("funcdef" if kind == "DEF" else "secdef")
            elif kind == "THREAD":
                node, pos = self.threaddef()
            else:
                as_name = not items and kind in ("END", "ELIF", "ELSE")
                node, pos = self.statement(as_name)
            if first is None:
                first = pos
            items.append(node)
        if first is None:
            return Tree("start", items)
        return tree("start", items, *first)

    def body(self, kind: str) -> Tree:
        """Items up to the block's ``end``/``elif``/``else`` (left for the caller)."""
        k = self.k
        items: list[Any] = []
        first: tuple[int, int] | None = None
        self.deeper()
        while True:
            i = self.i
            t = k[i]
            if t == "_NL":
                if first is None:
                    first = (self.ln[i], self.col[i])
                self.i = i + 1
                continue
            if t == "END" or t == "$END":
                break
            if t == "ELIF" or t == "ELSE":
                # Right after ":" a def/while/thread/else body reads them as names.
                if first is None and kind != "if":
                    node, pos = self.statement(True)
                    first = pos
                    items.append(node)
                    continue
                break
            if t == "ERR":
                raise self.fail(i)
            if t == "DEF":
                node, pos = self.funcdef("funcdef")
            elif t == "THREAD":
                node, pos = self.threaddef()
            elif t == "SEC" and items:
                raise self.fail(i)
            else:
                node, pos = self.statement(t == "SEC")
            if first is None:
                first = pos
            items.append(node)
        self.depth -= 1
        if first is None:
            return Tree("body", items)
        return tree("body", items, *first)

    def funcdef(self, data: str) -> tuple[Tree, tuple[int, int]]:
        d = self.i
        self.i += 1
        n = self.name()
        self.expect("LPAR")
        params: Tree | None = None
        if self.k[self.i] != "RPAR":
            params = self.params()
        self.expect("RPAR")
        self.expect("COLON")
        body = self.body("def")
        self.expect("END")
        self.expect("_NL")
        pos = (self.ln[d], self.col[d])
        return tree(data, [self.tok(n, "NAME"), params, body], *pos), pos

    def params(self) -> Tree:
        out: list[Any] = []
        while True:
            n = self.name()
            default = None
            kind = self.k[self.i]
            if kind == "EQUAL":
                self.i += 1
                default = self.expr(1)
                kind = self.k[self.i]
            elif kind == "COMP_OP" and self.v[self.i] == "==":
                self.i += 1
                raise self.fail(self.i - 1, 1)
            out.append(tree("param", [self.tok(n, "NAME"), default], self.ln[n], self.col[n]))
            if kind != "COMMA":
                break
            self.i += 1
        first = out[0].meta
        return tree("params", out, first.line, first.column)

    def threaddef(self) -> tuple[Tree, tuple[int, int]]:
        d = self.i
        self.i += 1
        n = self.name()
        self.expect("LPAR")
        self.expect("RPAR")
        self.expect("COLON")
        body = self.body("thread")
        self.expect("END")
        self.expect("_NL")
        pos = (self.ln[d], self.col[d])
        return tree("threaddef", [self.tok(n, "NAME"), body], *pos), pos

    # --- statements -------------------------------------------------------------------

    def statement(self, as_name: bool = False) -> tuple[Tree, tuple[int, int]]:
        """One statement from its first token; ``as_name``: that keyword is a name here."""
        i = self.i
        kind = self.k[i]
        pos = (self.ln[i], self.col[i])
        if kind == "IF":
            return self.if_stmt(), pos
        if kind == "WHILE":
            self.i += 1
            cond = self.expr(1)
            self.expect("COLON")
            body = self.body("while")
            self.expect("END")
            self.expect("_NL")
            return tree("while_stmt", [cond, body], *pos), pos
        if kind in _SIMPLE:
            self.i += 1
            node = tree(_SIMPLE[kind], [], *pos)
        elif kind == "LOCAL" or kind == "GLOBAL":
            self.i += 1
            n = self.name()
            value = None
            if self.k[self.i] == "EQUAL":
                self.i += 1
                value = self.expr(1)
            elif self.k[self.i] == "COMP_OP" and self.v[self.i] == "==":
                raise self.fail(self.i, 1)
            data = "local_decl" if kind == "LOCAL" else "global_decl"
            node = tree(data, [self.tok(n, "NAME"), value], *pos)
        elif kind == "RETURN":
            self.i += 1
            value = None if self.k[self.i] == "_NL" else self.expr(1)
            node = tree("return_stmt", [value], *pos)
        elif kind == "JOIN" or kind == "KILL":
            self.i += 1
            node = tree("join_stmt" if kind == "JOIN" else "kill_stmt", [self.expr(1)], *pos)
        elif kind in BEGINS_STATEMENT or (kind in ("END", "ELIF", "ELSE", "SEC") and not as_name):
            raise self.fail(i)
        else:
            e = self.expr(1)
            cpos = self.cpos
            if self.k[self.i] == "EQUAL" and self.postfix:
                self.i += 1
                node = tree("assign", [e, self.expr(1)], *cpos)
            else:
                node = tree("expr_stmt", [e], *cpos)
        i = self.i
        if not (self.k[i] in BEGINS_STATEMENT and self.named == i - 1):  # lark's empty _NL
            self.expect("_NL")
        return node, pos

    def if_stmt(self) -> Tree:
        i = self.i
        self.i += 1
        cond = self.expr(1)
        self.expect("COLON")
        children: list[Any] = [cond, self.body("if")]
        k = self.k
        while k[self.i] == "ELIF":
            e = self.i
            self.i += 1
            c = self.expr(1)
            self.expect("COLON")
            children.append(tree("elif_clause", [c, self.body("if")], self.ln[e], self.col[e]))
        if k[self.i] == "ELSE":
            e = self.i
            self.i += 1
            self.expect("COLON")
            children.append(tree("else_clause", [self.body("else")], self.ln[e], self.col[e]))
        else:
            children.append(None)
        self.expect("END")
        self.expect("_NL")
        return tree("if_stmt", children, self.ln[i], self.col[i])
