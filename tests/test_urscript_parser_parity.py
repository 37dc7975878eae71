"""The hand-written URScript parser (``syntax.py``) against the lark one it replaced (the oracle).

Random programs from the grammar's pieces (keywords in every place a name may stand among
them), the same mutated, every script of the repository: both parsers give equal trees with
equal token and node positions, or the same ``CompileError``. Then: linear work on the fuzz
harness's hostile inputs, counted in calls, not timed.
"""

from __future__ import annotations

import re
from importlib import resources

import pytest
from fuzz_strategies import fuzz
from fuzz_targets import _PROGRAMS, _SCRIPT_HOSTILE, count_calls, nested_defs
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from urscript_oracle import differences

from sdi_hw.drivers.ur import script as ds
from sdi_hw.fakes.ur.urscript import syntax

_WORDS = ["x", "l", "f", "t", "p", "end", "elif", "else", "sec", "and", "or", "xor", "not"]
_WORDS += ["run", "True", "false", "iffy", "orx", "andy", "passx", "define"]
names = st.sampled_from(_WORDS)
atoms = st.one_of(
    names,
    st.sampled_from(["0", "1.5", "2e3", ".5", "2147483648", '"s"', "'c'", "[]", "p[]"]),
    st.sampled_from(["p[1, 2]", "[1, [2]]", "f()", "run t()", "f(a=1, 2)", "(x)", "+x"]),
)
exprs = st.recursive(
    atoms,
    lambda e: st.one_of(
        st.builds(
            "{} {} {}".format, e, st.sampled_from("+ - * / % == != <= < and or xor".split()), e
        ),
        st.builds("({})".format, e),
        st.builds("-{}".format, e),
        st.builds("not {}".format, e),
        st.builds("{}[{}]".format, e, e),
        st.builds("{}({}, {})".format, names, e, e),
        st.builds("[{}, {}]".format, e, e),
    ),
    max_leaves=6,
)
simple = st.one_of(
    st.builds("{} = {}".format, names, exprs),
    st.builds("{}[{}] = {}".format, names, exprs, exprs),
    st.builds("local {} = {}".format, names, exprs),
    st.builds("global {} =\n{}".format, names, exprs),
    st.builds("return {}".format, exprs),
    exprs,
    st.sampled_from(["break", "continue", "return", "halt", "pass", "enter_critical"]),
    st.sampled_from(["join h", "kill h", "x = 1 pass", "x = 1 global y = 2", "f() # c"]),
)
blocks = st.recursive(
    simple.map(lambda s: [s]),
    lambda body: st.one_of(
        st.builds(lambda c, b: [f"if {c}:", *b, "end"], exprs, body),
        st.builds(lambda c, b, d: [f"if {c}:", *b, "else:", *d, "end"], exprs, body, body),
        st.builds(lambda c, b, d: [f"if {c}: {b[0]}", f"elif {c}:", *d, "end"], exprs, body, body),
        st.builds(lambda c, b: [f"while {c}:", *b, "end"], exprs, body),
        st.builds(lambda n, b: [f"def {n}(a, b=1):", *b, "end"], names, body),
        st.builds(lambda b: ["thread t():", *b, "end"], body),
        st.lists(body, min_size=2, max_size=3).map(lambda bs: [s for b in bs for s in b]),
    ),
    max_leaves=8,
)
indents = st.sampled_from(["", "  ", "\t", " \\\n "])
programs = st.builds(
    lambda lines, ind, wrap: "\n".join(
        (["def p():"] if wrap else []) + [ind + s for s in lines] + (["end"] if wrap else [])
    ),
    blocks,
    indents,
    st.booleans(),
)


#: The one known difference (see syntax.py): a keyword lark reads as a name, then a name it
#: cuts at a keyword (``-not iffy``); the hand-written lexer does not cut there.
_KNOWN = re.compile(
    r"\b(end|elif|else|sec|and|or|xor|not|run)[ \t\\\n]+(iffy|orx|andy|passx|define)"
)


def _mutated(text: str, ops: list[tuple[int, int, str]]) -> str:
    for kind, at, piece in ops:
        at %= len(text) + 1
        if kind == 0:
            text = text[:at] + piece + text[at:]
        elif kind == 1:
            text = text[:at] + text[at + len(piece) :]
        else:
            text = text[:at] + piece + text[at + 1 :]
    return text


_PIECES = st.sampled_from(["\n", " ", "(", ")", "[", "]", ",", "=", "==", ":", "end", "if"])
_PIECES |= st.sampled_from(["p[", "#", "\\", "\r", "1", "x", "and", "not", "-", "'", "def"])
mutations = st.lists(st.tuples(st.integers(0, 2), st.integers(0, 10_000), _PIECES), max_size=4)

#: Examples drawn per property (each a parse by both parsers), and how many were checked.
EXAMPLES = 1500
seen = {"valid": 0, "mutated": 0}


def test_random_programs_parse_as_lark_parses_them() -> None:
    @settings(parent=fuzz("round trip"), max_examples=EXAMPLES)
    @given(programs)
    def prop(text: str) -> None:
        seen["valid"] += 1
        assume(not _KNOWN.search(text))
        assert differences(text) is None, text

    prop()
    assert seen["valid"] >= EXAMPLES // 2


def test_mutated_programs_parse_or_fail_as_lark_does() -> None:
    @settings(parent=fuzz("round trip"), max_examples=EXAMPLES)
    @given(programs, mutations)
    def prop(text: str, ops: list[tuple[int, int, str]]) -> None:
        seen["mutated"] += 1
        text = _mutated(text, ops)
        assume(not _KNOWN.search(text))
        assert differences(text) is None, text

    prop()
    assert seen["mutated"] >= EXAMPLES // 2


def _repo_scripts() -> list[str]:
    control = resources.files("sdi_hw.drivers.ur").joinpath("control.script").read_text()
    out = [control, ds.render_control_program({}), *_PROGRAMS]
    out.append(ds.program("prog", ["movej([0, 1, 2, 3, 4, 5], a=1.2, v=0.5)", "sync()"]))
    out.append(ds.stop_program(2.0))
    for path in ("test_fake_ur_urscript.py", "test_fake_ur_urscript_force.py"):
        out += _literal_scripts(path)
    return out


def _literal_scripts(name: str) -> list[str]:
    """The string literals of a test module that look like programs (contain a ``def``)."""
    import ast
    from pathlib import Path

    tree = ast.parse((Path(__file__).parent / name).read_text())
    return [
        n.value
        for n in ast.walk(tree)
        if isinstance(n, ast.Constant) and isinstance(n.value, str) and "def " in n.value
    ]


@pytest.mark.parametrize("index", range(len(_repo_scripts())))
def test_repository_scripts_parse_as_lark_parses_them(index: int) -> None:
    text = _repo_scripts()[index]
    assert differences(text) is None


@pytest.mark.parametrize("kind", sorted(_SCRIPT_HOSTILE))
def test_hostile_inputs_parse_as_lark_parses_them(kind: str) -> None:
    assert differences(_SCRIPT_HOSTILE[kind](3000).decode("utf-8", "replace")) is None


def _parse_calls(text: str) -> int:
    def run() -> None:
        try:
            syntax.parse(text)
        except Exception:
            pass

    return count_calls(run)


@pytest.mark.parametrize("kind", sorted(_SCRIPT_HOSTILE))
def test_hostile_inputs_cost_linear_work(kind: str) -> None:
    make = _SCRIPT_HOSTILE[kind]
    small, big = _parse_calls(make(2_000).decode("utf-8", "replace")), 0
    big = _parse_calls(make(16_000).decode("utf-8", "replace"))
    assert big <= 8 * small * 1.25 + 50, (small, big)


def test_nested_defs_cost_linear_work_in_depth() -> None:
    w = [_parse_calls(nested_defs(d)) for d in (5, 40)]
    assert w[1] <= 10 * w[0], w
