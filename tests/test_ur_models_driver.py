"""The driver takes its arm from the controller: kinematics, workspace box and payload rating
follow the model the fake reports; a cell file naming another arm is refused; ``sdi probe ur``
reports the arm, serial number, software, Remote Control mode and safety status."""

from __future__ import annotations

import argparse
import json
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

import msgspec
import numpy as np
import pytest
from test_ur_arm_fake import WAIT, config_for

from sdi_hw.config.ur import URConfig, URLimits, Workspace
from sdi_hw.drivers.ur import probe
from sdi_hw.drivers.ur.arm import Arm
from sdi_hw.drivers.ur.errors import IllegalRequest, ModelMismatch, UnsupportedModel
from sdi_hw.drivers.ur.kinematics import arm_model, tcp_pose
from sdi_hw.drivers.ur.limits import MotionLimits
from sdi_hw.fakes.ur.controller import FakeURController


@asynccontextmanager
async def fake(**kw: object) -> AsyncIterator[FakeURController]:
    ctrl = FakeURController(unlock_delay_s=0.2, **kw)  # type: ignore[arg-type]
    await ctrl.start()
    try:
        yield ctrl
    finally:
        await ctrl.stop()


async def test_a_ur5e_gets_its_kinematics_box_and_payload() -> None:
    async with fake(model="UR5e") as ctrl:
        arm = Arm(config_for(ctrl.ports))
        assert arm.model is None  # not known before the controller says
        await arm.connect()
        try:
            assert arm.model is not None and arm.model.name == "UR5e"
            assert arm.limits.box == ((-0.85, 0.85), (-0.85, 0.85), (-0.2, 0.95))
            # the driver's forward kinematics of the arm's joints give the controller's pose
            tcp = tcp_pose(arm.joints(), ctrl.tcp_offset.tolist(), arm.model)
            assert np.allclose(tcp[:3], arm.tcp_pose()[:3], atol=1e-6)
            far = arm.tcp_pose()
            far[0] = 1.0  # inside a UR10e's box, outside a UR5e's
            with pytest.raises(IllegalRequest, match=r"workspace.x = \[-0.85, 0.85\] \(UR5e\)"):
                await arm.move_l(far)
            with pytest.raises(IllegalRequest, match="the UR5e's rating"):
                await arm.set_payload(6.0, [0, 0, 0])
            await arm.set_payload(4.5, [0, 0, 0.05])
            target = arm.joints()
            target[0] += 0.1
            end = await arm.move_j(target, timeout_s=WAIT)
            assert np.allclose(end.joints, target, atol=1e-4)
        finally:
            await arm.close()


async def test_a_cell_file_naming_another_arm_is_refused() -> None:
    async with fake(model="UR16e") as ctrl:
        arm = Arm(config_for(ctrl.ports, model="UR10e"))
        with pytest.raises(
            ModelMismatch, match=r"reports a UR16e .*get robot model': UR16.* UR10e"
        ):
            await arm.connect()
        assert not arm.rtde.is_streaming and not arm.dashboard.connected
        assert not ctrl.log.find("program_started")  # refused before anything was uploaded
        same = Arm(config_for(ctrl.ports, model="UR16e"))
        await same.connect(upload=False)
        assert same.model is not None and same.model.name == "UR16e"
        await same.close()


async def test_cb3_software_before_get_robot_model_needs_the_cell_files_model() -> None:
    async with fake(model="UR10", version="3.11.0.82155") as ctrl:
        arm = Arm(config_for(ctrl.ports))
        with pytest.raises(UnsupportedModel, match=r"set \[ur\] model in the cell file"):
            await arm.connect(upload=False)
        named = Arm(config_for(ctrl.ports, model="UR10"))
        await named.connect(upload=False)
        assert named.model is not None and named.model.name == "UR10"
        assert named.rtde.frequency_hz == 125.0
        await named.close()


def test_a_box_axis_the_cell_file_sets_is_kept() -> None:
    cfg = URConfig(limits=URLimits(workspace=Workspace(z=(0.0, 0.5))))
    limits = MotionLimits(cfg, arm_model("UR3e"))
    assert limits.box == ((-0.5, 0.5), (-0.5, 0.5), (0.0, 0.5))
    with pytest.raises(IllegalRequest, match="not known yet"):
        MotionLimits(URConfig()).check_workspace([0.0, 0.0, 0.0])
    assert MotionLimits(URConfig(model="UR10")).box[0] == (-1.3, 1.3)
    with pytest.raises(msgspec.ValidationError):
        msgspec.convert({"model": "UR20"}, URConfig)


def _probe_args(ports: dict[str, int]) -> argparse.Namespace:
    return argparse.Namespace(
        host="127.0.0.1",
        rtde_port=ports["rtde"],
        primary_port=ports["primary"],
        secondary_port=ports["secondary"],
        dashboard_port=ports["dashboard"],
        frequency=125.0,
        timeout=5.0,
        no_dashboard=False,
        json=True,
    )


@pytest.mark.parametrize(
    ("kw", "expect"),
    [
        (
            {"model": "UR3e", "remote_control": False},
            {
                "model": "UR3e",
                "robot_model": "UR3",
                "serial_number": "20203300001",
                "software_version": "5.11.1.108318",
                "remote_control": False,
                "dashboard_safety_status": "NORMAL",
            },
        ),
        (
            {"model": "UR10"},
            {
                "model": "UR10",
                "robot_model": "UR10",
                "serial_number": "2018100001",
                "software_version": "3.15.7.106331",
                "remote_control": None,  # a CB3 has no Remote Control mode
                "dashboard_safety_status": "NORMAL",  # from safetymode: no safetystatus on 3.x
            },
        ),
    ],
)
async def test_probe_reports_the_arm(
    kw: dict[str, object], expect: dict[str, object], capsys: pytest.CaptureFixture[str]
) -> None:
    async with fake(**kw) as ctrl:
        result = await probe.probe(_probe_args(ctrl.ports))
    probe.emit_json(result)
    obj = json.loads(capsys.readouterr().out.strip())
    assert {k: obj[k] for k in expect} == expect
