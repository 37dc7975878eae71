"""The URScript interpreter: grammar, compile errors, runtime errors, threads, scopes, maths."""

from __future__ import annotations

import asyncio
import math
import struct
import time

import pytest
from test_fake_ur_helpers import WAIT, robot_messages, running, send_script

from sdi_hw.fakes.ur.urscript.errors import CompileError, ScriptRuntimeError
from sdi_hw.fakes.ur.urscript.interpreter import Builtin, Interpreter
from sdi_hw.fakes.ur.urscript.parser import compile_program
from sdi_hw.fakes.ur.urscript.values import Pose


def _sync():
    yield


def run_script(text: str, max_cycles: int = 1000) -> tuple[list, int]:
    """Run a program with only sync/textmsg-like built-ins; returns (printed values, cycles)."""
    out: list = []
    table = {"sync": Builtin(_sync, True), "out": Builtin(out.append)}
    interp = Interpreter(compile_program(text, set(table)), table)
    cycles = 0
    while not interp.finished and cycles < max_cycles:
        interp.step()
        cycles += 1
    return out, cycles


def test_arithmetic_lists_poses_and_control_flow():
    out, _ = run_script(
        """def prog():
  a = 7 / 2
  b = 7 % 3 + 2 * -3
  out(a)
  out(b)
  l = [1, 2, 3]
  l[1] = 20
  out(l)
  q = p[0.1, 0.2, 0.3, 0, 0, 3.14]
  out(q[2])
  i = 0
  s = 0
  while i < 10:
    i = i + 1
    if i == 3:
      continue
    elif i > 6:
      break
    else:
      s = s + i
    end
  end
  out(s)
  out(True and not False or False)
  out(True xor True)
  out("a" + "b")
  out([1, 2] + [3, 4])
  out(2 * [1.5, 2])
end
"""
    )
    assert out[0] == 3.5 and out[1] == -5
    assert out[2] == [1, 20, 3]
    assert out[3] == 0.3
    assert out[4] == 1 + 2 + 4 + 5 + 6
    assert out[5] is True and out[6] is False
    assert out[7] == "ab" and out[8] == [4, 6] and out[9] == [3.0, 4]


def test_functions_defaults_kwargs_return_and_scopes():
    out, _ = run_script(
        """def prog():
  global counter = 0
  def add(a, b=10):
    local tmp = a + b
    counter = counter + 1
    return tmp
  end
  def bump():
    global counter
    counter = counter + 100
  end
  out(add(1))
  out(add(1, b=2))
  bump()
  out(counter)
  x = p[0,0,0,0,0,0]
  def mutate(v):
    v[0] = 9
    return v
  end
  y = mutate(x)
  out(x[0])
  out(y[0])
end
"""
    )
    assert out == [11, 3, 102, 0.0, 9]  # lists are passed by value


def test_threads_run_join_kill_interleave_per_cycle():
    out, _ = run_script(
        """def prog():
  global n = 0
  thread counter():
    while True:
      n = n + 1
      sync()
    end
  end
  thread finite():
    k = 0
    while k < 3:
      k = k + 1
      sync()
    end
    out("finite done")
  end
  h = run counter()
  f = run finite()
  join f
  out(n)
  kill h
  m = n
  sync()
  sync()
  out(n == m)
end
"""
    )
    assert out[0] == "finite done"
    assert 3 <= out[1] <= 5  # the counter thread ran once per cycle alongside
    assert out[2] is True  # killed threads stop


def test_compile_errors_syntax_and_unknown_name():
    with pytest.raises(CompileError) as e:
        compile_program("def prog():\n  x = (1 + \nend\n", {"sync"})
    assert e.value.text.startswith("syntax_error_on_line:2:")
    assert e.value.line == 2
    with pytest.raises(CompileError) as e:
        compile_program("def prog():\n  sync()\n  calldoesntexist()\nend\n", {"sync"})
    assert e.value.text == "compile_error_name_not_found:calldoesntexist:"
    assert (e.value.line, e.value.column) == (3, 3)
    with pytest.raises(CompileError) as e:
        compile_program("def prog():\n  h = run nothread()\nend\n", {"sync"})
    assert "nothread" in e.value.text
    with pytest.raises(CompileError):
        compile_program("def prog():\n  if True:\n    sync()\nend\n", {"sync"})  # missing end


@pytest.mark.parametrize(
    ("body", "text"),
    [
        ("l = [1, 2]\n  x = l[2]", "Index out of bounds"),
        ("x = 1 / 0", "Division by zero"),
        ("x = y + 1", "not initialized"),
        ("x = 1 + [1]", "Type error"),
        ("if 'a':\n  end", "condition must be a boolean"),
        ("while True:\n    x = 1\n  end", "too much behind"),
    ],
)
def test_runtime_errors_carry_text_and_position(body, text):
    with pytest.raises(ScriptRuntimeError, match=text) as e:
        run_script(f"def prog():\n  {body}\nend\n")
    assert e.value.line >= 2


def test_bare_statements_and_unnamed_program():
    prog = compile_program("x = 1\nout(x)\n", {"out"})
    assert prog.name == "<unnamed>" and len(prog.body) == 2


async def test_primary_reports_compile_error_and_program_keys():
    async with running() as ctrl:
        r, w = await asyncio.open_connection("127.0.0.1", ctrl.ports["primary"])
        w.write(b'def broken():\n  textmsg("x")\n  calldoesntexist()\nend\n')
        await w.drain()
        _, payload = await robot_messages(r, 10)
        line, col = struct.unpack(">II", payload[:8])
        assert (line, col) == (3, 3)
        assert payload[8:] == b"compile_error_name_not_found:calldoesntexist:"
        assert not ctrl.log.find("program_started")
        w.write(b'def good():\n  textmsg("hello ", 42)\n  x = [1][3]\nend\n')
        await w.drain()
        _, key = await robot_messages(r, 7)
        tlen = key[8]
        assert key[9 : 9 + tlen] == b"PROGRAM_XXX_STARTED" and key[9 + tlen :] == b"good"
        _, text = await robot_messages(r, 0)
        assert text == b"hello 42"
        _, exc = await robot_messages(r, 10)
        assert b"Index out of bounds" in exc[8:]
        assert struct.unpack(">I", exc[:4])[0] == 3
        _, key = await robot_messages(r, 7)
        assert b"PROGRAM_XXX_STOPPED" in key
        w.close()
        await w.wait_closed()


async def test_new_program_replaces_running_one_and_secondary_runs_alongside():
    async with running() as ctrl:
        t0 = time.monotonic()
        await send_script(
            ctrl.ports["secondary"],
            "def first():\n  while True:\n    write_output_integer_register(24, 1)\n"
            "    sync()\n  end\nend\n",
        )
        await ctrl.log.wait_for("program_started", t0, WAIT, name="first")
        await send_script(
            ctrl.ports["realtime"],
            "sec side():\n  write_output_integer_register(25, 5)\nend\n",
        )
        await ctrl.wait_until(lambda: ctrl.out_int[25] == 5, WAIT)
        assert ctrl.program_name == "first" and ctrl.runtime_state == 2
        await send_script(
            ctrl.ports["primary"],
            "def second():\n  write_output_integer_register(24, 2)\n  sleep(10)\nend\n",
        )
        await ctrl.log.wait_for("program_stopped", t0, WAIT, name="first")
        await ctrl.log.wait_for("program_started", t0, WAIT, name="second")
        await ctrl.wait_until(lambda: ctrl.out_int[24] == 2, WAIT)


async def test_pose_maths_and_kinematics_builtins():
    async with running() as ctrl:
        t0 = time.monotonic()
        await send_script(
            ctrl.ports["primary"],
            """def maths():
  p0 = get_actual_tcp_pose()
  q = get_inverse_kin(p0)
  p1 = get_forward_kin(q)
  write_output_float_register(24, pose_dist(p0, p1))
  a = p[0.1, 0, 0, 0, 0, 1.5707963]
  b = pose_trans(a, pose_inv(a))
  write_output_float_register(25, norm(b))
  c = pose_add(p[0.1, 0.2, 0.3, 0, 0, 0], p[0.1, 0, 0, 0, 0, 0])
  write_output_float_register(26, c[0])
  write_output_float_register(27, atan2(1, 1) + sqrt(4) + floor(2.7) + acos(1) + to_num("3"))
  if not get_inverse_kin_has_solution(p[5, 5, 5, 0, 0, 0]):
    write_output_integer_register(24, 2)
  end
  x = get_inverse_kin(p[5, 5, 5, 0, 0, 0])
end
""",
        )
        ev = await ctrl.log.wait_for("runtime_exception", t0, WAIT)
        assert "Inverse kinematics failed" in ev.detail["text"] and ev.detail["line"] == 15
        assert ctrl.out_double[24] == pytest.approx(0.0, abs=1e-9)
        assert ctrl.out_double[25] == pytest.approx(0.0, abs=1e-9)
        assert ctrl.out_double[26] == pytest.approx(0.2)
        assert ctrl.out_double[27] == pytest.approx(math.pi / 4 + 2 + 2 + 0 + 3)
        assert ctrl.out_int[24] == 2


def test_pose_value_prints_like_urscript():
    assert repr(Pose([0.1, 0, 0, 0, 0, 1])) == "p[0.1, 0, 0, 0, 0, 1]"


def test_script_splitter_waits_for_whole_blocks():
    from sdi_hw.fakes.ur.primary import ScriptSplitter

    sp = ScriptSplitter()
    prog = "def prog():\n  while True:\n    if x:\n      sync()\n    end\n  end  # loop\nend\n"
    assert sp.feed(prog[:20]) == []  # a block split over several reads
    assert sp.feed(prog[20:40]) == []
    assert sp.feed(prog[40:]) == [prog]
    assert sp.feed("movej([0, 0, 0, 0, 0, 0])\ntextmsg(1)\n") == [
        "movej([0, 0, 0, 0, 0, 0])\ntextmsg(1)\n"
    ]
    two = "def a():\n  sync()\nend\ndef b():\n  sync()\nend\n"
    assert sp.feed(two) == ["def a():\n  sync()\nend\n", "def b():\n  sync()\nend\n"]
    assert sp.feed("sec s():\n  x = 1\n") == []
    assert sp.feed("end\n") == ["sec s():\n  x = 1\nend\n"]
