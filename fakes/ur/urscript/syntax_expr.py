"""The token helpers and the expression half of the recursive-descent parser (``syntax.py``).

Expressions by precedence climbing over the grammar's levels (``or``/``xor``, ``and``,
``not``, comparison, ``+ -``, ``* / %``, unary ``- +``, indexing): each level's chain is a
loop, and only brackets recurse. Every node gets lark's ``meta.line``/``meta.column``: the
start of its first child's text, where a parenthesised child starts at its ``(``.
"""

from __future__ import annotations

from typing import Any

from lark import Token, Tree
from lark.tree import Meta

from sdi_hw.fakes.ur.urscript.errors import CompileError
from sdi_hw.fakes.ur.urscript.lexer import BEGINS_STATEMENT

#: Brackets and blocks the parser descends into before it refuses the program as too deep
#: (a tree nested this far is past the compiler's ``MAX_NESTING`` anyway).
MAX_DEPTH = 1000
NESTING_TEXT = "compile_error_nesting_too_deep:200:"
_WORDS = {"$END": "end_of_file", "_NL": "end_of_line"}
#: Binary operators: precedence (or/xor 1, and 2, comparison 4, + - 5, * / % 6).
_PREC = {"OR": 1, "XOR": 1, "AND": 2, "COMP_OP": 4, "ADD_OP": 5, "MUL_OP": 6}
_BOOL_OPS = {"OR": "or_op", "XOR": "xor_op", "AND": "and_op"}
_BINOP = {"COMP_OP": "compare", "ADD_OP": "binop", "MUL_OP": "binop"}
#: Keywords read as a name where an expression starts.
NAME_IN_EXPR = frozenset({"NAME", "END", "ELIF", "ELSE", "SEC", "AND", "OR", "XOR"})
#: Keywords read as a name where only a name can stand (def f, local x, a parameter).
_NAME_ONLY = frozenset(
    {"NAME", "END", "ELIF", "ELSE", "SEC", "AND", "OR", "XOR", "NOT", "RUN", "TRUE", "FALSE"}
    | {"__ANON_0", "__ANON_1"}
)
_LITERALS = {"NUMBER": "number", "STRING": "string"}
_WORD_ATOMS = {"TRUE": "true", "FALSE": "false", "__ANON_0": "true", "__ANON_1": "false"}

_new = object.__new__
_str_new = str.__new__


def tree(data: str, children: list[Any], line: int, col: int) -> Tree:
    """A ``Tree`` with lark's ``meta`` (``empty``, ``line``, ``column``), built directly."""
    t = _new(Tree)
    m = _new(Meta)
    m.__dict__ = {"empty": False, "line": line, "column": col}
    t.__dict__ = {"data": data, "children": children, "_meta": m}
    return t


class ExprParser:
    """An index into the token lists; ``expr`` leaves where its text started in ``cpos``."""

    def __init__(self, toks: Any) -> None:
        self.k: list[str]
        self.v: list[str]
        self.p: list[int]
        self.ln: list[int]
        self.col: list[int]
        self.k, self.v, self.p, self.ln, self.col = toks
        self.i = 0
        self.depth = 0
        self.cpos = (0, 0)
        #: The last keyword read as a name: a value, so lark's postlexer puts an (empty)
        #: ``_NL`` between it and a statement keyword right after it.
        self.named = -2
        #: Whether the last ``expr`` was a bare atom or index (an assignment target).
        self.postfix = False

    # --- tokens -----------------------------------------------------------------------

    def tok(self, i: int, kind: str | None = None) -> Token:
        """Token ``i`` as lark makes it (``kind``: its type, if not the lexed one)."""
        v = self.v[i]
        t = _str_new(Token, v)
        t.type = kind or self.k[i]
        t.value = v
        t.start_pos = s = self.p[i]
        t.line = t.end_line = self.ln[i]
        t.column = c = self.col[i]
        t.end_column = c + len(v)
        t.end_pos = s + len(v)
        return t

    def fail(self, i: int, shift: int = 0) -> CompileError:
        """The syntax error at token ``i``; ``shift``: lark lexes its first characters
        alone here (``p`` of ``p[``, ``=`` of ``==``) and fails at the next one."""
        k = self.k[i]
        line, col = self.ln[i], self.col[i] + shift
        word = _WORDS.get(k) or self.v[i][shift:].strip() or k
        if k in BEGINS_STATEMENT and self.named == i - 1:
            word = "end_of_line"
        if k == "ERR":  # lark: the unmatched character itself
            word = self.v[i]
        elif shift:
            word = self.v[i][shift:][0]
            # lark lexes on from the shift: an ``=`` right after ``==`` makes its ``==``
            nxt = i + 1
            glued = nxt < len(self.v) and self.ln[nxt] == line
            glued = glued and self.col[nxt] == self.col[i] + len(self.v[i])
            if self.v[i] == "==" and glued and self.v[nxt].startswith("="):
                word = "=="
        return CompileError(f"syntax_error_on_line:{line}:{word}:", line, col)

    def expect(self, kind: str) -> int:
        i = self.i
        if self.k[i] != kind:
            raise self.fail(i)
        self.i = i + 1
        return i

    def name(self) -> int:
        """A name where only a name can stand: a keyword (not a statement's) is one here."""
        i = self.i
        k = self.k[i]
        if k in _NAME_ONLY:
            self.i = i + 1
            if k != "NAME":
                self.named = i
            return i
        if k == "POSE_OPEN":  # lark lexes "p" here, then fails at "["
            raise self.fail(i, 1)
        raise self.fail(i)

    def deeper(self) -> None:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            i = self.i
            raise CompileError(NESTING_TEXT, self.ln[i], self.col[i])

    # --- expressions ------------------------------------------------------------------

    def expr(self, minp: int) -> Tree:
        """An expression of operators binding at least ``minp`` (1: any expression)."""
        k = self.k
        i = self.i
        if k[i] == "NOT" and minp <= 3:
            nots = []
            while k[i] == "NOT":
                nots.append(i)
                i += 1
            self.i = i
            left = self.expr(4)
            for j in reversed(nots):
                left = tree("not_op", [left], self.ln[j], self.col[j])
            cpos = (self.ln[nots[0]], self.col[nots[0]])
            postfix = False
        else:
            left = self.factor()
            cpos = self.cpos
            postfix = self.postfix
        compared = False
        while True:
            i = self.i
            kind = k[i]
            p = _PREC.get(kind)
            if p is None or p < minp:
                break
            if p == 4:
                if compared:
                    raise self.fail(i)
                compared = True
            self.i = i + 1
            right = self.expr(p + 1 if p != 4 else 5)
            postfix = False
            if p <= 2:
                left = tree(_BOOL_OPS[kind], [left, right], *cpos)
            else:
                left = tree(_BINOP[kind], [left, self.tok(i), right], *cpos)
        self.cpos = cpos
        self.postfix = postfix
        return left

    def factor(self) -> Tree:
        """Unary ``-``/``+`` (a loop), then an atom and its indexing."""
        k = self.k
        i = self.i
        signs = []
        while k[i] == "ADD_OP":
            signs.append(i)
            i += 1
        self.i = i
        node = self.atom()
        cpos = self.cpos
        while k[self.i] == "LSQB":
            self.i += 1
            self.deeper()
            idx = self.expr(1)
            self.depth -= 1
            self.expect("RSQB")
            node = tree("index", [node, idx], *cpos)
        if signs:
            for j in reversed(signs):
                if self.v[j] == "-":
                    node = tree("neg", [node], self.ln[j], self.col[j])
                cpos = (self.ln[j], self.col[j])
            self.postfix = False
        else:
            self.postfix = True
        self.cpos = cpos
        return node

    def atom(self) -> Tree:
        k = self.k
        i = self.i
        kind = k[i]
        pos = (self.ln[i], self.col[i])
        self.cpos = pos
        if kind in _LITERALS:
            self.i = i + 1
            return tree(_LITERALS[kind], [self.tok(i)], *pos)
        if kind in NAME_IN_EXPR or kind == "NOT":  # "not" where no not-test can stand
            self.i = i + 1
            if kind != "NAME":
                self.named = i
            if k[i + 1] == "LPAR":
                self.i = i + 2
                node = tree("call", [self.tok(i, "NAME"), *self.args()], *pos)
                self.cpos = pos
                return node
            return tree("var", [self.tok(i, "NAME")], *pos)
        if kind in _WORD_ATOMS:
            self.i = i + 1
            return tree(_WORD_ATOMS[kind], [], *pos)
        if kind == "LPAR":
            self.i = i + 1
            self.deeper()
            node = self.expr(1)
            self.depth -= 1
            self.expect("RPAR")
            self.cpos = pos
            return node
        if kind == "LSQB" or kind == "POSE_OPEN":
            self.i = i + 1
            items: list[Any] = [self.tok(i)] if kind == "POSE_OPEN" else []
            items += self.items()
            self.cpos = pos
            return tree("list" if kind == "LSQB" else "pose", items, *pos)
        if kind == "RUN":
            self.i = i + 1
            n = self.name()
            self.expect("LPAR")
            self.expect("RPAR")
            self.cpos = pos
            return tree("run_expr", [self.tok(n, "NAME")], *pos)
        raise self.fail(i)

    def items(self) -> list[Any]:
        """``[expr ("," expr)*] "]"`` after a ``[`` or ``p[``: the items, or ``[None]``."""
        if self.k[self.i] == "RSQB":
            self.i += 1
            return [None]
        self.deeper()
        out = [self.expr(1)]
        while self.k[self.i] == "COMMA":
            self.i += 1
            out.append(self.expr(1))
        self.depth -= 1
        self.expect("RSQB")
        return out

    def args(self) -> list[Any]:
        """A call's ``[arg ("," arg)*] ")"`` after its ``(``: the args, or ``[None]``."""
        k = self.k
        if k[self.i] == "RPAR":
            self.i += 1
            return [None]
        self.deeper()
        out = []
        while True:
            i = self.i
            if k[i] in NAME_IN_EXPR and k[i + 1] == "EQUAL":
                self.i = i + 2
                out.append(tree("kwarg", [self.tok(i, "NAME"), self.expr(1)], *self.pos(i)))
            else:
                out.append(self.expr(1))
            if k[self.i] != "COMMA":
                break
            self.i += 1
        self.depth -= 1
        self.expect("RPAR")
        return out

    def pos(self, i: int) -> tuple[int, int]:
        return self.ln[i], self.col[i]
