"""Third-party Python clients from the package registry against our fakes.

- pyrobotiqgripper 3.3.14 (pymodbus 3, synchronous) activates and moves the fake 2F.
- ft300python 1.0.2 fails at import on pymodbus 3.16 (it imports ``pymodbus.client.sync``
  from pymodbus 2). We assert that, then show its stream reader reading the fake FT 300 once
  a ten-line stand-in for the pymodbus 2 client is put in ``sys.modules``.

Both libraries block, so they run in a worker thread while the fakes serve on the loop.
"""

from __future__ import annotations

import asyncio
import importlib
import importlib.util
import logging
import sys
import types

import numpy as np
import pytest

from sdi_hw.fakes.robotiq.ft300_fake import FakeFT300
from sdi_hw.fakes.robotiq.gripper_fake import FakeGripper

pyrobotiqgripper = pytest.importorskip("pyrobotiqgripper")

WAIT_S = 20.0


@pytest.fixture(autouse=True)
def _quiet(caplog):
    caplog.set_level(logging.CRITICAL, logger="pymodbus")
    caplog.set_level(logging.CRITICAL, logger="pyrobotiqgripper")


def _part_between_fingers(world) -> None:
    p = world.p
    t = np.diag([1.0, -1.0, -1.0, 1.0])
    t[:3, 3] = (p.part_home[0], p.part_home[1], p.part_length_m / 2 + p.fingertip_in_flange[2])
    world.set_flange_pose(t)


async def test_pyrobotiqgripper_activates_and_moves_the_fake():
    async with FakeGripper(activation_s=0.5) as fake:

        def client() -> dict:
            g = pyrobotiqgripper.RobotiqGripper(com_port=fake.port, device_id=9)
            try:
                g.activate()
                out = {"activated": g.isActivated()}
                g.move(128, speed=255, force=100)
                out["mid"] = g.position()
                g.close()
                out["closed"] = g.position()
                g.open()
                out["open"] = g.position()
                _part_between_fingers(fake.world)
                g.close(force=50)
                out["grip"] = g.position()
                out["object"] = g.objectDetection()
                return out
            finally:
                g.disconnect()

        async with asyncio.timeout(WAIT_S):
            out = await asyncio.to_thread(client)
    assert out["activated"] is True
    assert abs(out["mid"] - 128) <= 1
    assert out["closed"] == fake.spec.closed_count
    assert out["open"] == fake.spec.open_count
    assert fake.spec.open_count < out["grip"] < fake.spec.closed_count
    assert out["object"]  # pyrobotiqgripper reports an object (a truthy status)
    assert fake.world.snapshot().part_grasped


ft300_spec = importlib.util.find_spec("ft300python")


@pytest.mark.skipif(ft300_spec is None, reason="ft300python is not installed")
def test_ft300python_does_not_import_on_pymodbus_3():
    sys.modules.pop("ft300python", None)
    with pytest.raises(ModuleNotFoundError) as info:
        importlib.import_module("ft300python")
    assert info.value.name == "pymodbus.client.sync"


def _pymodbus2_stand_in() -> types.ModuleType:
    """``pymodbus.client.sync.ModbusSerialClient`` as ft300python calls it (pymodbus 2 API:
    ``method=``, ``unit=``, a bare int as ``values``), on top of pymodbus 3."""
    from pymodbus.client import ModbusSerialClient as Client3

    class ModbusSerialClient:
        def __init__(self, method: str, port: str, **kw) -> None:
            assert method == "rtu"
            self._c = Client3(port, **kw)

        def connect(self) -> bool:
            return self._c.connect()

        def write_registers(self, address: int, values, unit: int = 0):
            values = [values] if isinstance(values, int) else list(values)
            return self._c.write_registers(address, values, device_id=unit)

        def close(self) -> None:
            self._c.close()

    mod = types.ModuleType("pymodbus.client.sync")
    mod.ModbusSerialClient = ModbusSerialClient  # type: ignore[attr-defined]
    return mod


@pytest.mark.skipif(ft300_spec is None, reason="ft300python is not installed")
async def test_ft300python_reads_the_fake_stream_with_a_pymodbus2_stand_in(monkeypatch):
    monkeypatch.setitem(sys.modules, "pymodbus.client.sync", _pymodbus2_stand_in())
    for name in ("ft300python", "ft300python.ft300_stream", "ft300python.ft300_modbusrtu"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    ft300_stream = importlib.import_module("ft300python.ft300_stream")
    async with FakeFT300(noise=(0.0,) * 6) as fake:

        def client() -> tuple[list[float], list[float]]:
            s = ft300_stream.FT300Stream(fake.port, timeout=1, zero_reset=False)
            try:
                return s.get_force_torque_raw(), s.get_force_torque_raw()
            finally:
                s.__del__()  # its own stop: 50 one-byte 0xFF writes, then close
                # ...and make the garbage collector's second __del__ call harmless.
                s.ser = types.SimpleNamespace(write=lambda _b: None, close=lambda: None)

        async with asyncio.timeout(WAIT_S):
            first, second = await asyncio.to_thread(client)
        truth = np.asarray(fake.world.wrist_wrench()) + fake.bias
        assert np.allclose(first, truth, atol=0.006) and np.allclose(second, truth, atol=0.006)
        async with asyncio.timeout(WAIT_S):
            await fake.stopped_by_jam.wait()  # its 0xFF run stopped the fake's stream
        assert not fake.streaming
