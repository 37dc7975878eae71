"""The cell's drivers, connected, behind the executive's ports: the one place that turns a cell
configuration (``sdi_hw.config.CellConfig``) into ``Devices``.

``sdi run`` uses it on the simulated cell and on real devices alike, and so can calibration
scripts and hardware tests: ``connect_cell(cfg, views, stack)`` connects the arm (TCP and
payload from ``[ur]``), the gripper (activated), the FT 300 (streaming), the camera and its tag
locator (fed with the flange pose from the arm's RTDE stream); ``stack`` closes them again in
reverse order. The service (``sdi_hw.service``) connects each device on its own with the same
steps (``connect_arm`` … ``start_camera``), so that one that is down does not keep the others
from coming up, and builds the vision of a run with ``hand_vision``.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from sdi_hw.config.camera import CameraConfig
from sdi_hw.config.cell import CellConfig
from sdi_hw.config.robotiq import FT300Config, GripperLinkConfig
from sdi_hw.config.ur import URConfig
from sdi_hw.drivers.camera.camera import Camera
from sdi_hw.drivers.camera.locate import TagLocator
from sdi_hw.drivers.camera.pose_history import PoseHistory
from sdi_hw.drivers.robotiq.ft300 import FT300
from sdi_hw.drivers.robotiq.ft300_payload import sensor_orientation_from_tcp
from sdi_hw.drivers.robotiq.gripper import Gripper
from sdi_hw.drivers.ur.arm import Arm
from sdi_hw.executive.adapters import devices_from_drivers
from sdi_hw.executive.hand_camera import ViewingVision
from sdi_hw.executive.health import HealthLimits
from sdi_hw.executive.ports import Devices
from sdi_hw.executive.state_relay import StateRelay, open_state_relay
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
    #: The run's states relayed to the simulated cell (``sim_control``); None on a real cell.
    relay: StateRelay | None = None


async def connect_arm(cfg: URConfig, stack: contextlib.AsyncExitStack) -> Arm:
    """The arm, its control program running, with the TCP and payload of ``cfg``."""
    arm = Arm(cfg)
    await arm.connect()
    stack.push_async_callback(arm.close)
    await set_tool(arm)
    return arm


async def set_tool(arm: Arm) -> None:
    """The TCP and payload of the arm's config (again after the control program restarted)."""
    await arm.set_tcp(arm.config.tcp)
    await arm.set_payload(arm.config.payload_kg, arm.config.payload_cog_m)


async def connect_gripper(cfg: GripperLinkConfig, stack: contextlib.AsyncExitStack) -> Gripper:
    """The 2F gripper, activated."""
    gripper = Gripper(cfg)
    await gripper.connect()
    stack.push_async_callback(gripper.close)
    await gripper.activate()
    return gripper


async def connect_ft(
    cfg: FT300Config, stack: contextlib.AsyncExitStack, *, auto_reconnect: bool = False
) -> FT300:
    """The FT 300, streaming (``auto_reconnect``: it reopens its port by itself after a loss)."""
    ft = FT300(cfg, auto_reconnect=auto_reconnect)
    # Closed whatever happens from here: a connect that fails after opening the port (its
    # identity not read) keeps the port's exclusive lock until it is closed.
    stack.push_async_callback(ft.close)
    await ft.connect()
    await ft.start_stream()
    return ft


async def start_camera(cfg: CameraConfig, stack: contextlib.AsyncExitStack) -> Camera:
    """The camera, streaming."""
    camera = Camera(cfg)
    await camera.start()
    stack.push_async_callback(camera.stop)
    return camera


def hand_vision(
    arm: Arm,
    camera: Camera,
    views: Mapping[str, Sequence[float]],
    stack: contextlib.AsyncExitStack,
) -> tuple[TagLocator, ViewingVision]:
    """The tag locator, fed with the flange pose from the arm's state stream while the camera
    streams (a frame is matched with the pose at its time; between looks nothing is kept, so
    the 500 Hz stream costs no pose conversions), and the executive's vision of a camera on
    the hand. ``stack`` closes the locator and takes the feed off the arm."""
    tcp_in_flange = pose_to_matrix(arm.config.tcp)
    flange_in_tcp = invert(tcp_in_flange)
    history = PoseHistory()

    def on_state(s: Any) -> None:
        if not camera.streaming:
            return
        with contextlib.suppress(Exception):  # a stale or repeated state: skip it
            history.add(time.monotonic(), pose_to_matrix(arm.tcp_pose()) @ flange_in_tcp)

    arm.rtde.listeners.append(on_state)
    stack.callback(_remove, arm.rtde.listeners, on_state)
    locator = TagLocator(camera, flange_pose_at=history.at)
    stack.push_async_callback(locator.close)
    return locator, ViewingVision(arm, locator, tcp_in_flange, views, camera)


def _remove(listeners: list[Any], listener: Any) -> None:
    with contextlib.suppress(ValueError):
        listeners.remove(listener)


async def connect_cell(
    cfg: CellConfig,
    views: Mapping[str, Sequence[float]],
    stack: contextlib.AsyncExitStack,
    *,
    limits: HealthLimits | None = None,
) -> Cell:
    """Connect every driver named by ``cfg``; ``stack`` closes them (reverse order).
    ``views``: the hand camera's view pose per body (``hand_camera.ViewingVision``);
    ``limits``: the health watcher's (``sdi_hw.executive.health``; default the real cell's)."""
    arm = await connect_arm(cfg.ur, stack)
    gripper = await connect_gripper(cfg.gripper, stack)
    # A replugged FT 300 comes back by itself, so an operator's retry can follow (the health
    # watcher faults the run on the loss meanwhile); the 2F's driver asks again by itself.
    ft = await connect_ft(cfg.ft300, stack, auto_reconnect=True)
    if ft.payload is not None:  # calibrated (sdi calibrate ft): weigh it out in any tilt
        ft.follow_orientation(sensor_orientation_from_tcp(arm.tcp_pose, cfg.ur.tcp))
    camera = await start_camera(cfg.camera, stack)
    locator, vision = hand_vision(arm, camera, views, stack)
    devices = devices_from_drivers(arm, gripper, ft, vision, camera=camera, limits=limits)
    relay = await open_state_relay(cfg.sim_control)
    if relay is not None:
        stack.push_async_callback(relay.close)
    return Cell(devices, arm, gripper, ft, camera, locator, relay)
