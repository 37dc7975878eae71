"""The simulated cell: every fake around one MuJoCo world, met by drivers only on the wire;
the cell configuration it writes; fault scheduling; ``sdi sim`` as a process."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sdi_hw.config import load_cell_config
from sdi_hw.drivers.robotiq.ft300 import FT300
from sdi_hw.errors import ConfigError
from sdi_hw.fakes.cell import SimCell
from sdi_hw.fakes.faults import Fault, load_faults

#: Generous bound on waits: the other core may be busy.
WAIT_S = 15.0
G = 9.81
ROOT = Path(__file__).resolve().parents[1]


async def test_ft300_driver_reads_the_tools_weight_from_the_physics(tmp_path: Path) -> None:
    async with asyncio.timeout(WAIT_S), SimCell("card") as cell:
        cfg_path = tmp_path / "cell.toml"
        cfg_path.write_text(cell.cell_config_toml())
        cfg = load_cell_config(cfg_path)  # the drivers' own loader accepts it
        e = cell.endpoints()
        assert cfg.ft300.port == e["ft300"]["port"] and cfg.gripper.port == e["gripper"]["port"]
        assert cfg.ur.rtde_port == e["ur"]["rtde"] and cfg.camera.source == e["webcam"]["url"]
        async with FT300(cfg.ft300) as ft:
            await ft.start_stream()
            with ft.subscribe() as sub:
                samples = [await sub.get() for _ in range(30)]
            await ft.stop_stream()
        raw = np.mean([s.raw for s in samples], axis=0) - np.array(cell.ft300.bias)
        # Tool hanging still, pointing down: +m·g along the sensor's z, over the serial wire.
        assert raw[2] == pytest.approx(cell.world.scene.tool_mass_kg * G, abs=0.1)
        assert np.abs(raw[:2]).max() < 0.1
        assert cell.world.stats().realtime and cell.world.stats().steps > 0


async def test_faults_fire_at_a_time_and_on_a_world_event() -> None:
    faults = [
        Fault(device="webcam", hook="black", at_s=0.05),
        Fault(device="world", hook="set_pad_friction", on="part_grasped", args={"mu_a": 0.1}),
    ]
    async with asyncio.timeout(WAIT_S), SimCell("card", faults=faults) as cell:
        world = cell.world
        await cell.wait_fired(1)
        assert [f.fault.hook for f in cell.fired] == ["black"] and cell.webcam.faults.is_black
        # Lower the open hand around the card in its holder (as the UR fake would, at 500 Hz,
        # 0.25 m/s) and close it: the grasp is the event.
        start = world.flange_pose()
        drop = start[2, 3] - (world.scene.t_flange_tcp[2, 3] + 0.085 - 0.04)
        n = int(drop / 0.25 * 500)
        for i in range(1, n + 1):
            target = start.copy()
            target[2, 3] -= drop * i / n
            world.set_flange_pose(target)
            await asyncio.sleep(0.002)
        world.set_finger_target(0.0)
        await cell.wait_fired(2)
        assert world.snapshot().part_grasped
        assert cell.fired[1].fault.hook == "set_pad_friction"
        assert world.model.geom_friction[world._g_pad1, 0] == pytest.approx(0.1)


def test_fault_files_are_checked(tmp_path: Path) -> None:
    f = tmp_path / "faults.toml"
    f.write_text('[[fault]]\nat_s = 1.0\ndevice = "ur"\nhook = "protective_stop"\n')
    assert load_faults(f) == [Fault("ur", "protective_stop", at_s=1.0)]
    for text, msg in [
        ('[[fault]]\nat_s = 1\ndevice = "arm"\nhook = "x"\n', "key 'device' = 'arm'"),
        ('[[fault]]\ndevice = "ur"\nhook = "estop"\n', "exactly one of 'at_s', 'on' or 'on_state'"),
        ('[[fault]]\non = "lunch"\ndevice = "ur"\nhook = "estop"\n', "key 'on' = 'lunch'"),
        ('[[fault]]\nat_s = -1\ndevice = "ur"\nhook = "estop"\n', "key 'at_s' = -1"),
        ('[[fault]]\nat_s = 1\ndevice = "ur"\nhook = "_x"\n', "a public hook name"),
        ('[[fault]]\nat_s = 1\ndevice = "ur"\nhook = "x"\nwhen = 3\n', "unknown key 'when'"),
        ("[[fault]\n", "not valid TOML"),
    ]:
        f.write_text(text)
        with pytest.raises(ConfigError, match=msg):
            load_faults(f)
    with pytest.raises(ConfigError, match="cannot read"):
        load_faults(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match=r"ur\.fly_away does not exist; ur has: .*estop"):
        SimCell("card", faults=[Fault("ur", "fly_away", at_s=0.0)])


@pytest.mark.slow
def test_sdi_sim_prints_endpoints_and_stops_on_sigterm(tmp_path: Path) -> None:
    out = tmp_path / "cell.toml"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sdi_hw.cli.main", "sim", "--json", "--config-out", str(out)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()  # blocks until the cell is up (or the process dies)
        assert line, proc.stderr.read() if proc.stderr else ""
        endpoints = json.loads(line)
        assert set(endpoints) >= {"ur", "gripper", "ft300", "webcam"}
        assert endpoints["webcam"]["url"].startswith("http://127.0.0.1:")
        assert Path(endpoints["gripper"]["port"]).exists()
        assert load_cell_config(out).ur.rtde_port == endpoints["ur"]["rtde"]
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=WAIT_S) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
