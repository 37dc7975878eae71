"""The cell's drivers, connected, behind the executive's ports: the one place that turns a cell
configuration (``sdi_hw.config.CellConfig``) into ``Devices``.

``sdi run`` uses it on the simulated cell and on real devices alike, and so can the service,
calibration scripts and hardware tests: ``connect_cell(cfg, views, stack)`` connects the arm
(TCP and payload from ``[ur]``), the gripper (activated), the FT 300 (streaming), the camera
and its tag locator (fed with the flange pose from the arm's RTDE stream); ``stack`` closes
them again in reverse order.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from sdi_hw.config.cell import CellConfig
from sdi_hw.drivers.camera.camera import Camera
from sdi_hw.drivers.camera.locate import TagLocator
from sdi_hw.drivers.camera.pose_history import PoseHistory
from sdi_hw.drivers.robotiq.ft300 import FT300
from sdi_hw.drivers.robotiq.gripper import Gripper
from sdi_hw.drivers.ur.arm import Arm
from sdi_hw.executive.adapters import devices_from_drivers
from sdi_hw.executive.hand_camera import ViewingVision
from sdi_hw.executive.ports import Devices
from sdi_hw.geometry import invert, pose_to_matrix


@dataclass
class Cell:
    """The connected drivers, as the executive's ``Devices`` (``devices``) and by name."""

    devices: Devices
    arm: Arm
    gripper: Gripper
    ft: FT300
    camera: Camera
    locator: TagLocator


async def connect_cell(
    cfg: CellConfig,
    views: Mapping[str, Sequence[float]],
    stack: contextlib.AsyncExitStack,
) -> Cell:
    """Connect every driver named by ``cfg``; ``stack`` closes them (reverse order).
    ``views``: the hand camera's view pose per body (``hand_camera.ViewingVision``)."""

    arm = Arm(cfg.ur)
    await arm.connect()
    stack.push_async_callback(arm.close)
    await arm.set_tcp(cfg.ur.tcp)
    await arm.set_payload(cfg.ur.payload_kg, cfg.ur.payload_cog_m)
    gripper = Gripper(cfg.gripper)
    await gripper.connect()
    stack.push_async_callback(gripper.close)
    await gripper.activate()
    ft = FT300(cfg.ft300)
    await ft.connect()
    stack.push_async_callback(ft.close)
    await ft.start_stream()
    # The locator needs the flange pose at each frame's time: from the arm's state stream.
    tcp_in_flange = pose_to_matrix(cfg.ur.tcp)
    flange_in_tcp = invert(tcp_in_flange)
    history = PoseHistory()

    def on_state(s: Any) -> None:
        with contextlib.suppress(Exception):  # a stale or repeated state: skip it
            history.add(time.monotonic(), pose_to_matrix(arm.tcp_pose()) @ flange_in_tcp)

    arm.rtde.listeners.append(on_state)
    camera = Camera(cfg.camera)
    await camera.start()
    stack.push_async_callback(camera.stop)
    locator = TagLocator(camera, flange_pose_at=history.at)
    stack.push_async_callback(locator.close)
    vision = ViewingVision(arm, locator, tcp_in_flange, views, camera)
    return Cell(devices_from_drivers(arm, gripper, ft, vision), arm, gripper, ft, camera, locator)
