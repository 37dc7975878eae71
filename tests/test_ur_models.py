"""The five arms on both sides: the driver's and the fake's kinematics (written apart) agree,
the fake's inverse kinematics undoes its forward kinematics, and ``--model`` sets what the fake
controller reports (dashboard, primary VERSION and CONFIGURATION_DATA / KINEMATICS_INFO)."""

from __future__ import annotations

import argparse
import asyncio
import math
import struct

import numpy as np
import pytest
from test_fake_ur_helpers import WAIT, read_primary, robot_messages, running

from sdi_hw.drivers.ur.errors import UnsupportedModel
from sdi_hw.drivers.ur.kinematics import MODELS as DRIVER_MODELS
from sdi_hw.drivers.ur.kinematics import arm_model, flange_matrix, reported_model
from sdi_hw.fakes.ur import cli as fake_cli
from sdi_hw.fakes.ur.controller import FakeURController
from sdi_hw.fakes.ur.errors import IKError, ModelError
from sdi_hw.fakes.ur.kinematics import for_model
from sdi_hw.fakes.ur.models import MODELS as FAKE_MODELS
from sdi_hw.fakes.ur.robot_config import CONFIGURATION_DATA, KINEMATICS_INFO

NAMES = ["UR3e", "UR5e", "UR10e", "UR16e", "UR10"]
#: The published d1, a2, a3, d4, d5, d6 (UR's DH page), written out once more by hand.
PUBLISHED = {
    "UR3e": (0.15185, -0.24355, -0.2132, 0.13105, 0.08535, 0.0921),
    "UR5e": (0.1625, -0.425, -0.3922, 0.1333, 0.0997, 0.0996),
    "UR10e": (0.1807, -0.6127, -0.57155, 0.17415, 0.11985, 0.11655),
    "UR16e": (0.1807, -0.4784, -0.36, 0.17415, 0.11985, 0.11655),
    "UR10": (0.1273, -0.612, -0.5723, 0.163941, 0.1157, 0.0922),
}


def test_both_sides_know_the_same_five_arms() -> None:
    assert list(DRIVER_MODELS) == list(FAKE_MODELS) == NAMES


@pytest.mark.parametrize("name", NAMES)
def test_both_sides_hold_the_published_parameters(name: str) -> None:
    d1, a2, a3, d4, d5, d6 = PUBLISHED[name]
    kin, arm = for_model(name), arm_model(name)
    assert kin.D == arm.d == (d1, 0.0, 0.0, d4, d5, d6)
    assert kin.A == arm.a == (0.0, a2, a3, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("name", NAMES)
def test_forward_kinematics_agree_to_1e_9(name: str) -> None:
    kin, arm = for_model(name), arm_model(name)
    rng = np.random.default_rng(sum(map(ord, name)))
    for _ in range(200):
        q = rng.uniform(-2 * math.pi, 2 * math.pi, 6)
        assert np.abs(kin.forward(q) - flange_matrix(q, arm)).max() < 1e-9


@pytest.mark.parametrize("name", NAMES)
def test_zero_pose_is_the_published_offsets(name: str) -> None:
    # All joints at 0: the arm stretched along −x, the flange at (a2 + a3, −(d4 + d6), d1 − d5)
    # pointing along −y (the DH frames of UR's drawing).
    d1, a2, a3, d4, d5, d6 = PUBLISHED[name]
    for t in (for_model(name).forward(np.zeros(6)), flange_matrix(np.zeros(6), arm_model(name))):
        assert t[:3, 3] == pytest.approx([a2 + a3, -(d4 + d6), d1 - d5], abs=1e-12)
        assert t[:3, 2] == pytest.approx([0.0, -1.0, 0.0], abs=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_inverse_kinematics_undo_forward_kinematics(name: str) -> None:
    kin, arm = for_model(name), arm_model(name)
    rng = np.random.default_rng(7 + len(name))
    n_checked = 0
    for _ in range(100):
        q = rng.uniform(-math.pi, math.pi, 6)
        if abs(math.sin(q[4])) < 0.05 or abs(math.sin(q[2])) < 0.05:
            continue  # a wrist or elbow singularity: q is not the only answer
        t = kin.forward(q)
        assert np.allclose(kin.inverse(t, q), q, atol=1e-6)
        sols = kin.inverse_all(t)
        assert 2 <= len(sols) <= 8
        for s in sols:  # every branch reaches the pose, by the driver's kinematics too
            assert np.abs(flange_matrix(s, arm) - t).max() < 1e-6
        n_checked += 1
    assert n_checked > 50


def test_reach_differs_between_models() -> None:
    # Far out along x at flange height: a UR10e reaches it, a UR3e does not.
    t = for_model("UR10e").forward([0.0, -0.3, 0.6, -0.3, -math.pi / 2, 0.0])
    assert np.linalg.norm(t[:2, 3]) > 1.0
    for_model("UR10e").inverse(t, np.zeros(6))
    with pytest.raises(IKError, match="out of reach"):
        for_model("UR3e").inverse(t, np.zeros(6))


def test_the_driver_reads_the_series_from_the_software() -> None:
    assert reported_model("UR10", 5).name == "UR10e"
    assert reported_model("UR10", 3).name == "UR10"
    assert reported_model("UR16", 5).name == "UR16e"
    assert reported_model("UR5e", 5).name == "UR5e"  # a reply that names the series too
    with pytest.raises(UnsupportedModel, match=r"UR5 on software 3\.x \(CB3\)"):
        reported_model("UR5", 3)
    with pytest.raises(UnsupportedModel, match="UR20"):
        reported_model("UR20", 5)


def test_model_and_version_must_fit() -> None:
    assert FakeURController(version="3.x").model.name == "UR10"  # CB3 software: the UR10
    assert FakeURController().model.name == "UR10e"
    assert FakeURController(model="ur5e").version[0] == 5  # the model's software
    with pytest.raises(ModelError, match=r"UR10 \(CB3\) runs PolyScope 3\.x"):
        FakeURController(model="UR10", version="5.x")
    with pytest.raises(ModelError, match="e-Series"):
        FakeURController(model="UR16e", version="3.x")
    with pytest.raises(ModelError, match="unknown UR model 'UR20'"):
        FakeURController(model="UR20")
    with pytest.raises(ModelError, match="controller version"):
        FakeURController(version="five")


async def test_the_cli_refuses_a_mismatched_pair(capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser()
    fake_cli.add_arguments(parser)
    args = parser.parse_args(["--ephemeral", "--model", "UR3e", "--version", "3.x"])
    assert await fake_cli._serve(args) == 2
    assert "a UR3e (e-Series) runs PolyScope 5.x" in capsys.readouterr().err


async def _dash(port: int, *commands: str) -> list[str]:
    r, w = await asyncio.open_connection("127.0.0.1", port)
    try:
        await asyncio.wait_for(r.readline(), WAIT)  # the greeting
        out = []
        for c in commands:
            w.write((c + "\n").encode())
            out.append((await asyncio.wait_for(r.readline(), WAIT)).decode().rstrip("\n"))
        return out
    finally:
        w.close()


def _subpackages(body: bytes) -> dict[int, bytes]:
    subs, pos = {}, 0
    while pos < len(body):
        size, kind = struct.unpack_from(">IB", body, pos)
        subs[kind] = body[pos + 5 : pos + size]
        pos += size
    return subs


@pytest.mark.parametrize(
    ("name", "version", "box"),
    [("UR16e", "5.11.1.108318", "(Dec 06 2021)"), ("UR10", "3.15.7.106331", "(Sep 20 2021)")],
)
async def test_the_model_sets_what_the_controller_reports(
    name: str, version: str, box: str
) -> None:
    model = FAKE_MODELS[name]
    async with running(model=name) as ctrl:
        got = await _dash(
            ctrl.ports["dashboard"], "get robot model", "get serial number", "PolyscopeVersion"
        )
        assert got == [model.type_name, model.serial_number, f"URSoftware {version} {box}"]
        r, w = await asyncio.open_connection("127.0.0.1", ctrl.ports["secondary"])
        try:
            _, payload = await robot_messages(r, 3)  # VERSION, first
            n = payload[0]
            assert payload[1 : 1 + n] == b"URControl"
            major, minor = struct.unpack_from(">BB", payload, 1 + n)
            assert f"{major}.{minor}" == ".".join(version.split(".")[:2])
            while True:
                mtype, body = await read_primary(r)
                if mtype == 16:
                    break
        finally:
            w.close()
    subs = _subpackages(body)
    # CONFIGURATION_DATA as URCL parses it: limits, speeds, defaults, DH a/d/α/θ, four int32
    cfg = subs[CONFIGURATION_DATA]
    vals = struct.unpack_from(">53d", cfg)
    assert vals[0:2] == (-2 * math.pi, 2 * math.pi)
    assert vals[12] == pytest.approx(math.radians(model.qd_max_deg_s[0]))
    assert vals[29:35] == model.a and vals[35:41] == model.d
    _, _, robot_type, _ = struct.unpack_from(">4i", cfg, 53 * 8)
    assert robot_type == {"UR16e": 4, "UR10": 2}[name]  # URCL's RobotType: UR16 = 4, UR10 = 2
    assert len(cfg) == 53 * 8 + 16
    kin = subs[KINEMATICS_INFO]
    dh = struct.unpack_from(">24d", kin, 24)  # after six uint32 checksums
    assert dh[6:12] == model.a and dh[12:18] == model.d
    assert len(kin) == 24 + 24 * 8 + 4


async def test_commands_the_software_predates_are_not_understood() -> None:
    async with running(model="UR10") as cb3:
        got = await _dash(
            cb3.ports["dashboard"], "safetystatus", "is in remote control", "setUserRole none"
        )
        assert got == [
            "could not understand: 'safetystatus'",  # e-Series 5.4+
            "could not understand: 'is in remote control'",  # e-Series 5.6+
            "Setting user role: none",  # CB3 only
        ]
    async with running(model="UR10", version="3.11.0.82155") as old:
        got = await _dash(old.ports["dashboard"], "get robot model", "get serial number")
        assert got == [
            "could not understand: 'get robot model'",
            "could not understand: 'get serial number'",
        ]
    async with running(model="UR5e", version="5.5.1.0", remote_control=False) as e55:
        got = await _dash(e55.ports["dashboard"], "get robot model", "setUserRole none", "stop")
        assert got[:2] == [
            "could not understand: 'get robot model'",
            "could not understand: 'setUserRole none'",
        ]
        assert got[2].startswith("Command is not allowed due to safety reasons")
