"""The executive's gripper commands against the real 2F driver and its fake on a pty: the
driver fits the port, speeds and forces the procedure asks for are brought into the model's
range (the driver refuses anything outside it), and a grasp without a part is a typed fault."""

from __future__ import annotations

import asyncio
import logging

import pytest
from doubles import default_cell, devices_for, plan_for

from sdi_hw.config import load_scenario
from sdi_hw.config.robotiq import GripperLinkConfig
from sdi_hw.drivers.robotiq.gripper import Gripper
from sdi_hw.executive.errors import NoObjectInGripper
from sdi_hw.executive.guards import require_object
from sdi_hw.executive.ports import Devices, GripperPort
from sdi_hw.executive.procedure import Procedure
from sdi_hw.fakes.robotiq.gripper_fake import FakeGripper

WAIT_S = 10.0


@pytest.fixture(autouse=True)
def _quiet_pymodbus(caplog):
    caplog.set_level(logging.CRITICAL, logger="pymodbus")


@pytest.fixture
async def gripper():
    async with FakeGripper(activation_s=0.05) as fake:
        cfg = GripperLinkConfig(
            port=fake.port,
            timeout_s=0.1,
            retries=1,
            activation_timeout_s=3.0,
            move_timeout_s=4.0,
            reconnect_timeout_s=1.0,
        )
        async with Gripper(cfg) as g:
            await g.activate()
            yield g


async def test_real_gripper_under_the_procedure(gripper):
    assert isinstance(gripper, GripperPort)
    sc = load_scenario("card")
    d = devices_for(default_cell(sc))
    proc = Procedure(
        Devices(arm=d.arm, gripper=gripper, ft=d.ft, vision=d.vision), sc, plan_for(sc)
    )
    async with asyncio.timeout(WAIT_S):
        # A regrasp chunk asks for a slow opening at a light force: below the 2F-85's
        # 20 mm/s and 20 N, which the driver would refuse; the procedure clamps them.
        out = await proc._grip(75.0, 2.0, 5.0)
        assert out.outcome == "reached" and out.width_mm == pytest.approx(75.0, abs=0.5)
        # Closing on nothing: the object guard names what happened.
        out = await proc._grip(0.0, 150.0, 40.0)
    with pytest.raises(NoObjectInGripper, match="ended 'reached'"):
        require_object(out, "grasp")
