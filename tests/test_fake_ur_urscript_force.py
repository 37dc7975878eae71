"""The URScript additions of issue 17 on a running fake: the line-break rules ur_rtde's program
needs, ``kill`` of an unset handle, force / teach / freedrive mode, the external wrench,
``zero_ftsensor`` and the state queries; each refusal a runtime exception."""

from __future__ import annotations

import time

import numpy as np
import pytest
from test_fake_ur_helpers import WAIT, running, send_script

from sdi_hw.fakes.ur.controller import FakeURController
from sdi_hw.fakes.ur.urscript.errors import CompileError
from sdi_hw.fakes.ur.urscript.parser import compile_program


async def run(ctrl: FakeURController, body: str) -> tuple[list[str], list[str]]:
    """Run ``def p(): body end`` to its end: (textmsg texts, runtime exception texts)."""
    t0 = time.monotonic()
    lines = "".join(f"  {line}\n" for line in body.strip("\n").splitlines())
    await send_script(ctrl.ports["primary"], f"def p():\n{lines}end\n")
    await ctrl.log.wait_for("program_stopped", t0, WAIT)
    texts = [e.detail["text"] for e in ctrl.log.find("textmsg", t0)]
    errors = [e.detail["text"] for e in ctrl.log.find("runtime_exception", t0)]
    return texts, errors


def test_line_break_after_equal_and_statements_sharing_a_line() -> None:
    prog = compile_program(
        "def p():\n  global a = # comment\n0    global b = 1\n  c = a\n  x = 1 if x: end\nend\n",
        {"textmsg"},
    )
    assert prog.name == "p"
    # a statement still ends at its line elsewhere: an open expression is a syntax error there
    with pytest.raises(CompileError, match="syntax_error_on_line:2:"):
        compile_program("def p():\n  x = (1 + \nend\n", set())
    with pytest.raises(CompileError, match="syntax_error_on_line:2:y:"):
        compile_program("def p():\n  x = 1 y = 2\nend\n", set())


async def test_kill_of_an_unset_handle_is_a_no_op_and_of_a_string_an_error() -> None:
    async with running() as ctrl:
        texts, errors = await run(ctrl, 'h = 0\nkill h\ntextmsg("after")')
        assert texts == ["after"] and errors == []
        _, errors = await run(ctrl, 'h = "x"\nkill h')
        assert errors == ["kill needs a thread handle"]


async def test_speedl_at_its_speed_still_takes_a_cycle() -> None:
    async with running() as ctrl:
        texts, errors = await run(
            ctrl,
            "i = 0\nwhile i < 50:\n  speedl([0, 0, 0.001, 0, 0, 0], 10)\n  i = i + 1\nend\n"
            "stopl(1)\ntextmsg(i)",
        )
        assert errors == [] and texts == ["50"]


async def test_force_mode_moves_along_the_selected_axis_only() -> None:
    async with running() as ctrl:
        start = ctrl.tcp_pose.copy()
        _, errors = await run(
            ctrl,
            "force_mode_set_damping(0.05)\nforce_mode_set_gain_scaling(1.0)\n"
            "force_mode(p[0, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 0], [5, 0, 0, 0, 0, 0], 2, "
            "[0.05, 0.05, 0.05, 0.5, 0.5, 0.5])\nsleep(0.5)\nend_force_mode()",
        )
        assert errors == []
        moved = ctrl.tcp_pose - start
        assert moved[0] > 1e-4  # along +x, the way it pushed with nothing against it
        assert np.abs(moved[1:3]).max() < 1e-9
        assert ctrl.compliance.mode is None


@pytest.mark.parametrize(
    ("call", "text"),
    [
        ("force_mode(p[0,0,0,0,0,0], [0,0,1,0,0,0], [0,0,1,0,0,0], 1, [1,1,1,1,1,1])", "type 1"),
        ("force_mode(p[0,0,0,0,0,0], [0,0,2,0,0,0], [0,0,1,0,0,0], 2, [1,1,1,1,1,1])", "0 or 1"),
        ("force_mode(p[0,0,0,0,0,0], [0,0,1,0,0,0], [0,0,1,0,0,0], 2, [1,1,-1,1,1,1])", ">= 0"),
        ("force_mode(p[0,0,0,0,0,0], [0,0,1,0,0,0], [0,0,1], 2, [1,1,1,1,1,1])", "6 numbers"),
        ("force_mode_set_damping(1.5)", "outside [0, 1]"),
        ("force_mode_set_gain_scaling(3)", "outside [0, 2]"),
        ('freedrive_mode([1,1,1,1,1,1], "world")', "unknown feature"),
        ("ft_rtde_input_enable(True, -1)", "sensor_mass"),
        ("set_gravity([0, 0])", "3 numbers"),
        ("get_actual_joint_positions_history(100000)", "steps back"),
    ],
)
async def test_bad_arguments_are_runtime_exceptions(call: str, text: str) -> None:
    async with running() as ctrl:
        _, errors = await run(ctrl, call)
        assert len(errors) == 1 and text in errors[0]
        assert ctrl.compliance.mode is None


async def test_teach_mode_and_freedrive_switch_the_compliant_mode() -> None:
    async with running() as ctrl:
        texts, errors = await run(
            ctrl,
            'teach_mode()\ntextmsg("on")\nsync()\nend_teach_mode()\n'
            'freedrive_mode([0, 0, 1, 0, 0, 0], "tool")\ntextmsg(get_freedrive_status())\n'
            "end_freedrive_mode()",
        )
        assert errors == [] and texts == ["on", "0"]
        assert ctrl.compliance.mode is None


async def test_the_external_wrench_replaces_the_sensor_and_zeroing_subtracts() -> None:
    async with running() as ctrl:
        ctrl.registers.external_ft = [1.0, 2.0, 3.0, 0.0, 0.0, 0.0]
        ctrl.payload_kg = 0.0  # else its weight is taken off the reading, as from the sensor's
        t0 = time.monotonic()
        await send_script(
            ctrl.ports["primary"],
            "def p():\n  ft_rtde_input_enable(True, 0.3, [0, 0, 0.02], [0, 0, 0.01])\n"
            "  while True:\n    sync()\n  end\nend\n",
        )
        await ctrl.log.wait_for("program_started", t0, WAIT)
        await ctrl.wait_until(lambda: ctrl.external_ft, WAIT)
        await ctrl.wait_until(lambda: abs(abs(ctrl.tcp_force[2]) - 3.0) < 1e-6, WAIT)
        # tool down: the flange's x is the base's, z the base's -z
        assert ctrl.tcp_force[:3] == pytest.approx([1.0, -2.0, -3.0], abs=1e-6)
        ctrl.zero_ft()
        await ctrl.wait_until(lambda: float(np.abs(ctrl.tcp_force).max()) < 1e-9, WAIT)


async def test_state_queries() -> None:
    async with running() as ctrl:
        texts, errors = await run(
            ctrl,
            "sleep(0.02)\n"
            "textmsg(is_within_safety_limits([0, 0, 0, 0, 0, 7]))\n"
            "textmsg(is_within_safety_limits(get_actual_joint_positions()))\n"
            "textmsg(is_within_safety_limits(p[5, 0, 0, 0, 0, 0]))\n"
            "textmsg(pose_dist(get_target_waypoint(), get_actual_tcp_pose()))\n"
            "textmsg(norm(get_joint_torques()))\n"
            "textmsg(tool_contact(p[0, 0, -1, 0, 0, 0]))\n"
            "textmsg(length(get_actual_joint_positions_history(1)))\n"
            "set_target_payload(1.5, [0, 0, 0.05], [0.1, 0.1, 0.1, 0, 0, 0])\n"
            "textmsg(get_target_payload())\ntextmsg(get_target_payload_inertia()[0])\n"
            "textmsg(pose_dist(get_actual_tool_flange_pose(), get_actual_tcp_pose()))",
        )
        assert errors == []
        assert texts[:3] == ["False", "True", "False"]
        assert float(texts[3]) == 0.0 and float(texts[4]) < 1e-6
        assert texts[5] == "0" and texts[6] == "6"
        assert texts[7] == "1.5" and texts[8] == "0.1" and float(texts[9]) == 0.0
