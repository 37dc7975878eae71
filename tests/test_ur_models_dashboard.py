"""ur_rtde's ``DashboardClient`` calls every one of its methods against the fake controller.

It compares some replies exactly (``play``, ``stop``, ``pause``, ``unlock protective stop``),
looks for a substring in others (``Loading program:``, ``true`` of ``running`` and ``is in
remote control``, ``True`` of ``isProgramSaved``, a number from ``get serial number``) and
passes the rest through; the child process lists any method it did not call, so a new
ur_rtde release's method fails here until it is covered. ur_rtde blocks holding the GIL, so
it runs in a child process (as in ``test_fake_ur_third_party.py``); ``DashboardClient`` takes a
port, so the fake's ports are the OS's.
"""

from __future__ import annotations

import time

import pytest
from test_fake_ur_helpers import WAIT, run_child, running, send_script

pytest.importorskip("dashboard_client")

CHILD = r"""
import json, sys
from dashboard_client import DashboardClient

d = DashboardClient("127.0.0.1", int(sys.argv[1]), False)
out, called = {}, set()

def call(name, *args):
    called.add(name)
    try:
        out[name] = getattr(d, name)(*args)
    except Exception as exc:  # ur_rtde throws RuntimeError with the controller's reply
        out[name] = "raised: " + str(exc)

call("connect")
call("isConnected")
for name in ("polyscopeVersion", "getRobotModel", "getSerialNumber", "isInRemoteControl",
             "robotmode", "safetymode", "safetystatus", "programState", "running",
             "getLoadedProgram", "isProgramSaved"):
    call(name)
call("popup", "from ur_rtde")
call("closePopup")
call("closeSafetyPopup")
call("addToLog", "from ur_rtde")
call("unlockProtectiveStop")
call("pause")           # the test's program is running
out["paused"] = d.programState()
call("play")
out["playing"] = d.programState()
call("stop")
out["stopped"] = d.running()
out["play_again"] = None
try:
    d.play()            # nothing loaded any more
except Exception as exc:
    out["play_again"] = str(exc)
call("loadURP", "/programs/none.urp")
# setUserRole takes a ur_rtde::UserRole, which the Python module does not bind: send what it
# sends (1.6 sends "restricted" whatever the role) through its own send/receive
called.update({"setUserRole", "send", "receive"})
try:
    d.setUserRole(0)
except TypeError:
    out["setUserRole_bound"] = False
d.send("setUserRole restricted\n")
out["setUserRole"] = d.receive()
call("powerOff")
out["after_power_off"] = d.robotmode()
call("restartSafety")
call("powerOn")
out["after_power_on"] = d.robotmode()
call("brakeRelease")
out["after_brake_release"] = d.robotmode()
call("shutdown")
call("quit")
call("disconnect")
methods = {m for m in dir(DashboardClient) if not m.startswith("_")}
out["uncalled"] = sorted(methods - called)
print(json.dumps(out, default=str), flush=True)
"""


async def test_ur_rtde_dashboard_client_against_the_fake() -> None:
    async with running(model="UR5e") as ctrl:
        t0 = time.monotonic()
        await send_script(
            ctrl.ports["primary"], "def idle():\n  while True:\n    sync()\n  end\nend\n"
        )
        await ctrl.log.wait_for("program_started", t0, WAIT)
        got = await run_child(CHILD, str(ctrl.ports["dashboard"]))
        assert ctrl.robot_mode == 7  # RUNNING again after restart safety, power on, release
    assert got.pop("uncalled") == []
    assert got["isConnected"] is True
    assert got["polyscopeVersion"] == "5.11.1.108318"  # ur_rtde's regex of the reply
    assert got["getRobotModel"] == "UR5"
    assert got["getSerialNumber"] == "20205500001"
    assert got["isInRemoteControl"] is True
    assert got["robotmode"] == "Robotmode: RUNNING"
    assert got["safetymode"] == "Safetymode: NORMAL"
    assert got["safetystatus"] == "Safetystatus: NORMAL"
    assert got["programState"] == "PLAYING idle"
    assert got["running"] is True
    assert got["getLoadedProgram"] == "No program loaded"
    assert got["isProgramSaved"] is False  # it looks for "True"; the reply is "true idle"
    # the exact comparisons passed: nothing raised
    for name in ("unlockProtectiveStop", "pause", "play", "stop"):
        assert got[name] is None, (name, got[name])
    assert got["paused"] == "PAUSED idle" and got["playing"] == "PLAYING idle"
    assert got["stopped"] is False
    assert got["play_again"] == "Failed to execute: play"
    assert got["loadURP"] == "raised: File not found: /programs/none.urp"
    assert got["after_power_off"] == "Robotmode: POWER_OFF"
    assert got["after_power_on"] == "Robotmode: IDLE"
    assert got["after_brake_release"] == "Robotmode: RUNNING"
    assert got["setUserRole_bound"] is False
    assert got["setUserRole"] == "could not understand: 'setUserRole restricted'"  # CB3 only
