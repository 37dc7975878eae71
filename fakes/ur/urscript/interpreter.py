"""A cooperative URScript interpreter: each program thread is a Python generator.

The controller calls :meth:`Interpreter.step` once per control cycle. Each live thread runs
until it ends its cycle (``sync()``, a motion built-in still in progress, ``sleep``) — a
``yield`` in the generator. A thread that runs too many statements without ending its cycle
raises the controller's "runtime too much behind" error instead of hanging the fake.
Threads interleave only at cycle ends, so ``enter_critical``/``exit_critical`` hold trivially.
"""

from __future__ import annotations

from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass, field
from typing import Any, cast

from lark import Token, Tree

from sdi_hw.fakes.ur.urscript.errors import ScriptRuntimeError
from sdi_hw.fakes.ur.urscript.operators import binop, compare
from sdi_hw.fakes.ur.urscript.parser import Program
from sdi_hw.fakes.ur.urscript.values import Pose, check_value, copy_value

#: Statements one thread may run in one control cycle before the controller gives up on it.
MAX_STEPS_PER_CYCLE = 20_000
#: All threads together may run this many times as many (the cycle's time is shared).
ALL_THREADS_FACTOR = 4
#: Threads alive at once, the main one included (the real limit is undocumented: unverified).
MAX_THREADS = 32

Gen = Generator[None, None, Any]


@dataclass
class Builtin:
    """A built-in function; ``blocking`` ones are generator functions that take physical time."""

    fn: Callable[..., Any]
    blocking: bool = False


class _Return(Exception):
    def __init__(self, value: Any) -> None:
        self.value = value


class _Break(Exception):
    pass


class _Continue(Exception):
    pass


class Halt(Exception):
    """``halt``: the program stops."""


@dataclass
class Frame:
    locals: dict[str, Any]
    declared_global: set[str] = field(default_factory=set)
    is_global: bool = False


@dataclass
class ThreadHandle:
    """The value ``run name()`` returns."""

    name: str
    gen: Iterator[None]
    done: bool = False
    steps: int = 0

    def __repr__(self) -> str:
        return f"<thread {self.name}>"


def _num(tok: Token) -> int | float:
    s = str(tok)
    if "." in s or "e" in s or "E" in s:
        return float(s)
    return int(s)


class Interpreter:
    """Runs one compiled :class:`Program` against a table of built-ins."""

    def __init__(
        self, program: Program, builtins: dict[str, Builtin], max_steps: int = MAX_STEPS_PER_CYCLE
    ) -> None:
        self.program = program
        #: Statements one thread may run per cycle (all threads: ALL_THREADS_FACTOR times).
        self.max_steps = max_steps
        self.builtins = builtins
        self.globals: dict[str, Any] = {}
        self.threads: list[ThreadHandle] = []
        main = ThreadHandle("main", self._run_main())
        self.main = main
        self.threads.append(main)
        self.current: ThreadHandle = main
        self.finished = False
        #: Statements run by all threads in this cycle.
        self.cycle_steps = 0
        self._stmt = {
            "assign": self._s_assign,
            "local_decl": self._s_local,
            "global_decl": self._s_global,
            "expr_stmt": self._s_expr,
            "return_stmt": self._s_return,
            "break_stmt": self._s_break,
            "continue_stmt": self._s_continue,
            "halt_stmt": self._s_halt,
            "pass_stmt": self._s_pass,
            "critical_stmt": self._s_pass,
            "join_stmt": self._s_join,
            "kill_stmt": self._s_kill,
            "if_stmt": self._s_if,
            "while_stmt": self._s_while,
            "funcdef": self._s_pass,
            "threaddef": self._s_pass,
        }

    # --- scheduling ---------------------------------------------------------------------

    def step(self) -> None:
        """Run every live thread up to the end of this cycle. Raises ScriptRuntimeError/Halt."""
        if self.finished:
            return
        self.cycle_steps = 0
        for th in list(self.threads):
            if th.done:
                continue
            self.current = th
            th.steps = 0
            try:
                next(th.gen)
            except StopIteration:
                th.done = True
                if th is self.main:
                    self.finished = True
                    return
            except Halt:
                self.finished = True
                raise
            except ScriptRuntimeError:
                self.kill()
                raise
            except RecursionError:
                self.kill()
                raise ScriptRuntimeError("Stack overflow: calls nested too deeply") from None
            except Exception as exc:  # the controller's boundary: see below
                # Whatever else a program provokes ends as the controller's runtime exception
                # (reported on the primary interface), never as a Python error out of the cycle.
                self.kill()
                raise ScriptRuntimeError(f"Runtime error: {type(exc).__name__}: {exc}") from None
        self.threads = [t for t in self.threads if not t.done]

    def _run_main(self) -> Gen:
        frame = Frame(self.globals, is_global=True)
        try:
            yield from self._body(self.program.body, frame)
        except _Return:
            pass

    # --- statements ---------------------------------------------------------------------

    def _body(self, stmts: list[Any], fr: Frame) -> Gen:
        for st in stmts:
            if isinstance(st, Tree):
                self._count(st)
                yield from self._stmt[st.data](st, fr)

    def _count(self, st: Tree) -> None:
        """One statement more in this cycle; too many is the controller's "too much behind"."""
        th = self.current
        th.steps += 1
        self.cycle_steps += 1
        if th.steps > self.max_steps or self.cycle_steps > ALL_THREADS_FACTOR * self.max_steps:
            raise self._err(st, "Runtime is too much behind")

    def _err(self, node: Tree | Token, text: str) -> ScriptRuntimeError:
        if isinstance(node, Token):
            return ScriptRuntimeError(text, node.line or 0, node.column or 0)
        meta = node.meta
        line = getattr(meta, "line", 0) if not meta.empty else 0
        col = getattr(meta, "column", 0) if not meta.empty else 0
        return ScriptRuntimeError(text, line, col)

    def _s_pass(self, st: Tree, fr: Frame) -> Gen:
        return
        yield

    def _s_expr(self, st: Tree, fr: Frame) -> Gen:
        yield from self.ev(st.children[0], fr)

    def _s_local(self, st: Tree, fr: Frame) -> Gen:
        name, expr = st.children
        val = 0 if expr is None else copy_value((yield from self.ev(expr, fr)))
        fr.locals[str(name)] = val
        fr.declared_global.discard(str(name))

    def _s_global(self, st: Tree, fr: Frame) -> Gen:
        name, expr = st.children
        fr.declared_global.add(str(name))
        if expr is not None:
            self.globals[str(name)] = copy_value((yield from self.ev(expr, fr)))
        elif str(name) not in self.globals:
            self.globals[str(name)] = 0

    def _store(self, fr: Frame, name: str, val: Any) -> None:
        if fr.is_global or name in fr.declared_global:
            self.globals[name] = val
        elif name in fr.locals:
            fr.locals[name] = val
        elif name in self.globals:
            self.globals[name] = val
        else:
            fr.locals[name] = val

    def _s_assign(self, st: Tree, fr: Frame) -> Gen:
        target, expr = st.children
        val = copy_value((yield from self.ev(expr, fr)))
        if isinstance(target, Tree) and target.data == "var":
            self._store(fr, str(target.children[0]), val)
        elif isinstance(target, Tree) and target.data == "index":
            container = yield from self.ev(target.children[0], fr)
            idx = yield from self.ev(target.children[1], fr)
            self._setitem(target, container, idx, val)
        else:
            raise self._err(st, "Cannot assign to this expression")

    def _setitem(self, node: Tree, container: Any, idx: Any, val: Any) -> None:
        if not isinstance(container, list):
            raise self._err(node, "Type error: index assignment on a non-list")
        if not isinstance(idx, int) or isinstance(idx, bool):
            raise self._err(node, "Type error: list index must be an integer")
        if not 0 <= idx < len(container):
            raise self._err(node, f"Index out of bounds: {idx} (length {len(container)})")
        container[idx] = val

    def _s_return(self, st: Tree, fr: Frame) -> Gen:
        expr = st.children[0]
        val = None if expr is None else (yield from self.ev(expr, fr))
        raise _Return(val)

    def _s_break(self, st: Tree, fr: Frame) -> Gen:
        raise _Break
        yield

    def _s_continue(self, st: Tree, fr: Frame) -> Gen:
        raise _Continue
        yield

    def _s_halt(self, st: Tree, fr: Frame) -> Gen:
        raise Halt
        yield

    def _s_join(self, st: Tree, fr: Frame) -> Gen:
        h = yield from self.ev(st.children[0], fr)
        if not isinstance(h, ThreadHandle):
            raise self._err(st, "join needs a thread handle")
        while not h.done:
            yield

    def _s_kill(self, st: Tree, fr: Frame) -> Gen:
        h = yield from self.ev(st.children[0], fr)
        if type(h) is int:  # a handle variable never set (its initial 0): nothing to kill
            return None
        if not isinstance(h, ThreadHandle):
            raise self._err(st, "kill needs a thread handle")
        if h is self.current:
            h.done = True
            raise _Return(None)
        h.done = True
        close = getattr(h.gen, "close", None)
        if close is not None:
            close()

    def _truth(self, node: Tree, v: Any) -> bool:
        if isinstance(v, bool):
            return v
        if isinstance(v, int | float):
            return v != 0
        raise self._err(node, "Type error: a condition must be a boolean")

    def _s_if(self, st: Tree, fr: Frame) -> Gen:
        cond, body, *rest = st.children
        if self._truth(st, (yield from self.ev(cond, fr))):
            yield from self._body(body.children, fr)
            return
        for clause in rest:
            if clause is None:
                continue
            if clause.data == "elif_clause":
                c, b = clause.children
                if self._truth(clause, (yield from self.ev(c, fr))):
                    yield from self._body(b.children, fr)
                    return
            else:
                yield from self._body(clause.children[0].children, fr)
                return

    def _s_while(self, st: Tree, fr: Frame) -> Gen:
        cond, body = st.children
        while self._truth(st, (yield from self.ev(cond, fr))):
            try:
                yield from self._body(body.children, fr)
            except _Break:
                break
            except _Continue:
                continue
            self._count(st)

    # --- expressions --------------------------------------------------------------------

    def ev(self, node: Any, fr: Frame) -> Gen:
        """Evaluate an expression node (a generator: user functions may take physical time)."""
        if isinstance(node, Token):  # a bare "(" expr ")" collapsing to a token never happens
            raise self._err(node, "Unexpected token")
        d = node.data
        ch = node.children
        if d == "number":
            return _num(ch[0])
        if d == "var":
            name = str(ch[0])
            if name in fr.locals:
                return fr.locals[name]
            if name in self.globals:
                return self.globals[name]
            raise self._err(node, f"Variable '{name}' is not initialized")
        if d == "string":
            return str(ch[0])[1:-1]
        if d == "true":
            return True
        if d == "false":
            return False
        if d == "call":
            return (yield from self._call(node, fr))
        if d == "binop":
            a = yield from self.ev(ch[0], fr)
            b = yield from self.ev(ch[2], fr)
            return self._binop(node, str(ch[1]), a, b)
        if d == "compare":
            a = yield from self.ev(ch[0], fr)
            b = yield from self.ev(ch[2], fr)
            try:
                return compare(str(ch[1]), a, b)
            except ScriptRuntimeError as exc:
                raise self._err(node, exc.text) from None
        if d == "neg":
            v = yield from self.ev(ch[0], fr)
            if isinstance(v, list):
                return type(v)(-x for x in v)
            if not isinstance(v, int | float):
                raise self._err(node, "Type error: cannot negate this value")
            return -v
        if d == "and_op":
            a = yield from self.ev(ch[0], fr)
            if not self._truth(node, a):
                return False
            return self._truth(node, (yield from self.ev(ch[1], fr)))
        if d == "or_op":
            a = yield from self.ev(ch[0], fr)
            if self._truth(node, a):
                return True
            return self._truth(node, (yield from self.ev(ch[1], fr)))
        if d == "xor_op":
            a = self._truth(node, (yield from self.ev(ch[0], fr)))
            b = self._truth(node, (yield from self.ev(ch[1], fr)))
            return a != b
        if d == "not_op":
            return not self._truth(node, (yield from self.ev(ch[0], fr)))
        if d == "index":
            c = yield from self.ev(ch[0], fr)
            i = yield from self.ev(ch[1], fr)
            if not isinstance(c, list):
                raise self._err(node, "Type error: indexing a non-list")
            if not isinstance(i, int) or isinstance(i, bool):
                raise self._err(node, "Type error: list index must be an integer")
            if not 0 <= i < len(c):
                raise self._err(node, f"Index out of bounds: {i} (length {len(c)})")
            return c[i]
        if d == "list":
            out = []
            for c in ch:
                if c is not None:
                    v = yield from self.ev(c, fr)
                    if isinstance(v, list) and any(isinstance(x, list) for x in v):
                        raise self._err(node, "Type error: lists nest at most two deep")
                    out.append(v)
            return out
        if d == "pose":
            vals = []
            for c in ch[1:]:
                if c is not None:
                    vals.append((yield from self.ev(c, fr)))
            if len(vals) != 6 or not all(isinstance(v, int | float) for v in vals):
                raise self._err(node, "A pose needs 6 numbers")
            return Pose(float(v) for v in vals)
        if d == "run_expr":
            return self._run_thread(node)
        raise self._err(node, f"Unsupported expression {d}")

    def _binop(self, node: Tree, op: str, a: Any, b: Any) -> Any:
        try:
            return binop(op, a, b)
        except ScriptRuntimeError as exc:
            raise self._err(node, exc.text) from None

    def value(self, node: Tree | Token, v: Any) -> Any:
        """``v`` checked as a URScript value (``values.check_value``); else an error here."""
        try:
            return check_value(v)
        except ScriptRuntimeError as exc:
            raise self._err(node, exc.text) from None

    def _run_thread(self, node: Tree) -> ThreadHandle:
        name = str(node.children[0])
        tdef = self.program.threads[name]
        body = tdef.children[1].children

        def gen() -> Gen:
            try:
                yield from self._body(body, Frame({}))
            except _Return:
                pass

        if sum(not t.done for t in self.threads) >= MAX_THREADS:
            raise self._err(node, f"Too many threads (at most {MAX_THREADS})")
        h = ThreadHandle(name, gen())
        self.threads.append(h)
        return h

    def _call(self, node: Tree, fr: Frame) -> Gen:
        name_tok = node.children[0]
        name = str(name_tok)
        args: list[Any] = []
        kwargs: dict[str, Any] = {}
        for a in node.children[1:]:
            if a is None:
                continue
            if isinstance(a, Tree) and a.data == "kwarg":
                kwargs[str(a.children[0])] = yield from self.ev(a.children[1], fr)
            else:
                args.append((yield from self.ev(a, fr)))
        fdef = self.program.functions.get(name)
        if fdef is not None:
            return (yield from self._call_user(node, fdef, args, kwargs))
        b = self.builtins[name]
        try:
            if b.blocking:
                result = yield from b.fn(*args, **kwargs)
                return None if result is None else self.value(name_tok, result)
            result = b.fn(*args, **kwargs)
        except ScriptRuntimeError as exc:
            if not exc.line:
                tok = cast(Token, name_tok)  # a call's first child is its NAME
                exc.line, exc.column = tok.line or 0, tok.column or 0
            raise
        except TypeError as exc:
            raise self._err(name_tok, f"Wrong arguments to {name}: {exc}") from None
        except (ValueError, ArithmeticError) as exc:
            # sqrt("a"), floor(1e400), pow(-1, 0.5) …: the built-in's argument is bad.
            raise self._err(name_tok, f"{name}: bad argument ({exc})") from None
        return None if result is None else self.value(name_tok, result)

    def _call_user(self, node: Tree, fdef: Tree, args: list[Any], kwargs: dict[str, Any]) -> Gen:
        params = fdef.children[1]
        names: list[tuple[str, Any]] = []
        if params is not None:
            for p in params.children:
                names.append((str(p.children[0]), p.children[1]))
        if len(args) > len(names):
            raise self._err(node, f"Too many arguments to {fdef.children[0]}")
        local: dict[str, Any] = {}
        for (pname, _default), val in zip(names, args, strict=False):
            local[pname] = copy_value(val)
        for pname, default in names[len(args) :]:
            if pname in kwargs:
                local[pname] = copy_value(kwargs.pop(pname))
            elif default is not None:
                local[pname] = yield from self.ev(default, Frame(local))
            else:
                raise self._err(node, f"Missing argument '{pname}' to {fdef.children[0]}")
        if kwargs:
            raise self._err(node, f"Unknown keyword argument {next(iter(kwargs))}")
        try:
            yield from self._body(fdef.children[2].children, Frame(local))
        except _Return as r:
            return r.value
        return None

    def kill(self) -> None:
        """Stop every thread (a new program replaces this one, or the controller stops it)."""
        for th in self.threads:
            th.done = True
            close = getattr(th.gen, "close", None)
            if close is not None:
                close()
        self.finished = True
