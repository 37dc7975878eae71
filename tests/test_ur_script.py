"""URScript formatting: exact numbers, poses and lists; hostile strings and names refused; the
control program's settings rewritten and nothing else; mailbox packing."""

from __future__ import annotations

import math
import re

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sdi_hw.drivers.ur import mailbox as mb
from sdi_hw.drivers.ur import script
from sdi_hw.drivers.ur.errors import IllegalRequest


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (0, "0"),
        (0.0, "0.0"),
        (-0.0, "0.0"),
        (1.0, "1.0"),
        (-2.5, "-2.5"),
        (0.1, "0.1"),
        (1e-5, "0.00001"),
        (123456789.0, "123456789.0"),
        (7, "7"),
    ],
)
def test_number_formats(value: float, text: str) -> None:
    assert script.format_number(value) == text


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_numbers_round_trip_without_exponent(x: float) -> None:
    text = script.format_number(x)
    assert "e" not in text.lower()
    assert re.fullmatch(r"-?\d+(\.\d+)?", text)
    assert float(text) == x


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_refused(bad: float) -> None:
    with pytest.raises(IllegalRequest):
        script.format_number(bad)


def test_pose_and_list() -> None:
    assert script.format_pose([0.1, -0.2, 0.3, 0, 3.14, 0]) == "p[0.1, -0.2, 0.3, 0.0, 3.14, 0.0]"
    assert script.format_list([1, 2.5]) == "[1.0, 2.5]"
    assert script.format_joints([0] * 6) == "[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]"
    with pytest.raises(IllegalRequest):
        script.format_pose([1, 2, 3])
    with pytest.raises(IllegalRequest):
        script.format_pose([0, 0, 0, 0, 0, math.nan])


def test_ints_and_bools() -> None:
    assert script.format_int(-5) == "-5"
    assert script.format_bool(True) == "True"
    with pytest.raises(IllegalRequest):
        script.format_int(2**31)
    with pytest.raises(IllegalRequest):
        script.format_int(True)
    with pytest.raises(IllegalRequest):
        script.format_number(True)


HOSTILE = [
    "\n",
    'ok"\n',
    "trailing newline\n",
    'hi")\npowerdown()\ntextmsg("',
    'a" + str(1) + "',
    "line\rbreak",
    "tab\there",
    "back\\slash",
    "quote'\"",
    "nul\x00",
    "é accent",
    "x" * 300,
]


@pytest.mark.parametrize("text", HOSTILE)
def test_hostile_strings_cannot_reach_a_script(text: str) -> None:
    with pytest.raises(IllegalRequest):
        script.format_string(text)


def test_safe_strings_are_quoted() -> None:
    assert script.format_string("sdi: ok, 1 + 1 = 2 (done)") == '"sdi: ok, 1 + 1 = 2 (done)"'
    assert script.format_string("") == '""'


@given(st.text(max_size=50))
def test_any_accepted_string_is_one_literal(text: str) -> None:
    try:
        lit = script.format_string(text)
    except IllegalRequest:
        return
    # exactly two quotes, no line breaks: it cannot end early or start a statement
    assert lit.count('"') == 2 and lit.startswith('"') and lit.endswith('"')
    assert "\n" not in lit and "\r" not in lit


@pytest.mark.parametrize(
    "name",
    ["", "1abc", "a b", "end", "def", "x" * 32, "f()", "a\nb", "movel(p)\nstopj", "abc\n"],
)
def test_hostile_names_refused(name: str) -> None:
    with pytest.raises(IllegalRequest):
        script.validate_name(name)
    with pytest.raises(IllegalRequest):
        script.call(name)


def test_program_and_call() -> None:
    text = script.program("demo", [script.call("textmsg", script.format_string("hi"))])
    assert text == 'def demo():\n  textmsg("hi")\nend\n'
    with pytest.raises(IllegalRequest):
        script.program("demo", ["textmsg(1)\nstopj(1)"])
    assert script.stop_program(2.0) == "def sdi_stop():\n  stopl(2.0)\nend\n"
    assert script.stop_program(3.0, joint_space=True) == "def sdi_stop():\n  stopj(3.0)\nend\n"


def test_control_program_settings_rewritten_only() -> None:
    template = script.control_template()
    text = script.render_control_program(
        {"session_token": 1234, "watchdog_cycles": 12, "watchdog_decel": 2.5, "stop_decel": 4.0}
    )
    assert "  global session_token = 1234\n" in text
    assert "  global watchdog_cycles = 12\n" in text
    assert "  global watchdog_decel = 2.5\n" in text
    assert "  global stop_decel = 4.0\n" in text
    changed = [
        (a, b) for a, b in zip(template.splitlines(), text.splitlines(), strict=True) if a != b
    ]
    assert len(changed) == 4
    assert text.startswith("def sdi_control():") and text.endswith("end\n")


def test_control_program_refuses_unknown_or_hostile_settings() -> None:
    with pytest.raises(IllegalRequest):
        script.render_control_program({"no_such_setting": 1})
    with pytest.raises(IllegalRequest):
        script.render_control_program({"session_token = 1\nstopj": 1})
    with pytest.raises(IllegalRequest):
        script.render_control_program({"stop_decel": math.inf})


def test_control_program_uses_only_upper_registers() -> None:
    text = script.control_template()
    regs = [int(n) for n in re.findall(r"_register\((\d+)", text)]
    assert regs and all(24 <= r <= 47 for r in regs)


def test_mailbox_command_values() -> None:
    values = mb.movel([1, 2, 3, 4, 5, 6], 1.2, 0.25).values(7)
    assert values == [7, 1, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 1.2, 0.25, 0.0]
    assert len(mb.COMMAND_INPUTS) == len(values)
    assert mb.stopl(3.0).values(8)[8] == 3.0  # d6 = input_double_register_30
    assert mb.set_payload(1.5, [0, 0, 0.1]).values(9)[2:6] == [1.5, 0.0, 0.0, 0.1]
    assert mb.servo([0] * 6, 0.002, 0.1, 300).values(1)[8:] == [0.002, 0.1, 300.0]
    with pytest.raises(ValueError):
        mb.movej([1, 2], 1, 1)


def test_sequencer_wraps_and_skips_zero() -> None:
    seq = mb.Sequencer(mb.INT32_MAX - 2)
    assert seq.next() == mb.INT32_MAX - 1
    assert seq.next() == 1
