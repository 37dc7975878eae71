"""The simulated cell: every device fake around one MuJoCo world, on loopback and ptys.

``SimCell`` starts the world's real-time stepping thread, then the UR controller fake (TCP),
the 2F gripper and FT 300 fakes (pseudo-terminals) and the webcam fake (HTTP MJPEG), all
holding the same :class:`MujocoWorld`. Drivers meet them only on the wire: ``endpoints()``
and ``cell_config_toml()`` say where.

Faults are scheduled from a TOML file (``--faults``), each entry at a time after start or on a
world event, calling one of a fake's public fault hooks::

    [[fault]]
    at_s = 12.0                 # seconds after the cell started ...
    device = "ur"               # ur | gripper | ft300 | webcam | world
    hook = "protective_stop"
    [[fault]]
    on = "part_grasped"         # ... or on an event: part_grasped | part_released |
    device = "gripper"          #     part_dropped | part_inserted
    hook = "slip_part"
    delay_s = 2.0               # optional, after the event
    args = {}                   # keyword arguments of the hook
"""

from __future__ import annotations

import asyncio
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fakes.robotiq.ft300_fake import FakeFT300
from fakes.robotiq.gripper_fake import FakeGripper
from fakes.ur.controller import FakeURController
from fakes.webcam.fake import WebcamFake
from fakes.webcam.render import RenderSettings
from fakes.world.mujoco_world import MujocoWorld
from fakes.world.scene import CellLayout
from sdi_hw.config import load_scenario
from sdi_hw.config.camera import CameraConfig, Intrinsics, TagLayout
from sdi_hw.errors import ConfigError
from sdi_hw.geometry import invert, matrix_to_pose

DEVICES = ("ur", "gripper", "ft300", "webcam", "world")
EVENTS = ("part_grasped", "part_released", "part_dropped", "part_inserted")
#: How often the fault scheduler looks at the world for events (s): the 2F polls at 100 Hz.
EVENT_POLL_S = 0.01
WEBCAM_FPS = 15.0


@dataclass(frozen=True)
class Fault:
    """One scheduled call of a fake's fault hook."""

    device: str
    hook: str
    at_s: float | None = None
    on: str | None = None
    delay_s: float = 0.0
    args: dict[str, Any] = field(default_factory=dict)


def load_faults(path: str | Path) -> list[Fault]:
    """Read and check a faults file (``ConfigError`` naming the entry and what is wrong)."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except OSError as exc:
        raise ConfigError(f"cannot read faults file {p}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    unknown = set(data) - {"fault"}
    if unknown:
        raise ConfigError(f"{p}: unknown key '{sorted(unknown)[0]}' (only [[fault]] entries)")
    out = []
    for i, entry in enumerate(data.get("fault", [])):
        where = f"{p}: fault[{i}]"
        extra = set(entry) - {"device", "hook", "at_s", "on", "delay_s", "args"}
        if extra:
            raise ConfigError(f"{where}: unknown key '{sorted(extra)[0]}'")
        device, hook = entry.get("device"), entry.get("hook")
        if device not in DEVICES:
            raise ConfigError(f"{where}: key 'device' = {device!r}: one of {', '.join(DEVICES)}")
        if not isinstance(hook, str) or not hook or hook.startswith("_"):
            raise ConfigError(f"{where}: key 'hook' = {hook!r}: a public hook name")
        at_s, on = entry.get("at_s"), entry.get("on")
        if (at_s is None) == (on is None):
            raise ConfigError(f"{where}: give exactly one of 'at_s' or 'on'")
        if at_s is not None and (not isinstance(at_s, int | float) or at_s < 0):
            raise ConfigError(f"{where}: key 'at_s' = {at_s!r}: a time >= 0 s")
        if on is not None and on not in EVENTS:
            raise ConfigError(f"{where}: key 'on' = {on!r}: one of {', '.join(EVENTS)}")
        args = entry.get("args", {})
        if not isinstance(args, dict):
            raise ConfigError(f"{where}: key 'args' = {args!r}: a table of keyword arguments")
        delay = float(entry.get("delay_s", 0.0))
        out.append(Fault(device, hook, None if at_s is None else float(at_s), on, delay, args))
    return out


class SimCell:
    """The whole simulated cell. ``await start()`` → endpoints; ``await stop()``."""

    def __init__(
        self,
        scenario: str = "card",
        *,
        faults: list[Fault] | None = None,
        layout: CellLayout | None = None,
        intrinsics: Intrinsics | None = None,
        webcam_fps: float = WEBCAM_FPS,
    ) -> None:
        self.scenario = load_scenario(scenario)
        self.world = MujocoWorld(self.scenario, layout=layout)
        self.intrinsics = intrinsics or Intrinsics()
        self.ur = FakeURController(self.world)
        self.gripper = FakeGripper(self.world, model=self.scenario.gripper.model)
        self.ft300 = FakeFT300(self.world)
        settings = RenderSettings.from_intrinsics(self.intrinsics)
        self.webcam = WebcamFake(self.world, settings, fps=webcam_fps)
        self.faults = list(faults or [])
        self._targets: dict[str, object] = {
            "ur": self.ur.faults,
            "gripper": self.gripper,
            "ft300": self.ft300,
            "webcam": self.webcam.faults,
            "world": self.world,
        }
        for f in self.faults:
            if not callable(getattr(self._targets[f.device], f.hook, None)):
                raise ConfigError(
                    f"fault hook {f.device}.{f.hook} does not exist; {f.device} has: "
                    + ", ".join(self.hooks(f.device))
                )
        self._endpoints: dict[str, Any] = {}
        self._scheduler: asyncio.Task[None] | None = None
        #: (seconds after start, fault) of every fault fired so far.
        self.fired: list[tuple[float, Fault]] = []
        self._fired_event: asyncio.Event | None = None

    def hooks(self, device: str) -> list[str]:
        """The public fault hooks a faults file may name for ``device``."""
        t = self._targets[device]
        return sorted(n for n in dir(t) if not n.startswith("_") and callable(getattr(t, n)))

    async def start(self) -> dict[str, Any]:
        self.world.start()
        try:
            ur_ports = await self.ur.start()
            gripper_port = await self.gripper.start()
            ft_port = await self.ft300.start()
            self.webcam.start()
        except BaseException:
            await self.stop()
            raise
        self._endpoints = {
            "ur": dict(ur_ports),
            "gripper": {"port": gripper_port},
            "ft300": {"port": ft_port},
            "webcam": {"url": self.webcam.url},
        }
        self._fired_event = asyncio.Event()
        if self.faults:
            self._scheduler = asyncio.create_task(self._schedule(), name="sim-faults")
        return self._endpoints

    async def stop(self) -> None:
        """Stop everything that started, in reverse order (idempotent)."""
        if self._scheduler is not None:
            self._scheduler.cancel()
            await asyncio.gather(self._scheduler, return_exceptions=True)
            self._scheduler = None
        self.webcam.stop()
        await self.ft300.stop()
        await self.gripper.stop()
        await self.ur.stop()
        self.world.stop()

    async def __aenter__(self) -> SimCell:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    async def wait_fired(self, n: int) -> None:
        """Until ``n`` faults have fired (wrap in ``asyncio.timeout``)."""
        assert self._fired_event is not None, "start() the cell first"
        while len(self.fired) < n:
            self._fired_event.clear()
            await self._fired_event.wait()

    def endpoints(self) -> dict[str, Any]:
        return dict(self._endpoints)

    def camera_config(self) -> CameraConfig:
        """The camera driver's config for this cell: tag layouts and hand-eye from the world."""
        scene, lay = self.world.scene, self.world.scene.layout
        return CameraConfig(
            source=self.webcam.url,
            intrinsics=self.intrinsics,
            cam_in_flange=_pose6(lay.cam_in_flange),
            part_tag=TagLayout(
                tag_id=lay.part_tag_id,
                size_m=lay.part_tag_size_m,
                body_in_tag=_pose6(invert(scene.t_part_tag)),
            ),
            hole_tag=TagLayout(
                tag_id=lay.hole_tag_id,
                size_m=lay.hole_tag_size_m,
                body_in_tag=_pose6(invert(scene.t_hole_tag)),
            ),
        )

    def cell_config_toml(self) -> str:
        """A cell configuration file pointing the drivers at this cell's endpoints."""
        e = self._endpoints
        ur = e["ur"]
        cam = self.camera_config()
        lines = [
            "# Written by `sdi sim`: the drivers' cell configuration for the simulated cell.",
            "# On hardware only these endpoints (and calibration) change.",
            f'scenario = "{self.scenario.name}"',
            "",
            "[ur]",
            'host = "127.0.0.1"',
            f"rtde_port = {ur['rtde']}",
            f"primary_port = {ur['primary']}",
            f"secondary_port = {ur['secondary']}",
            f"realtime_port = {ur['realtime']}",
            f"dashboard_port = {ur['dashboard']}",
            f"payload_kg = {self.world.scene.tool_mass_kg}",
            "",
            "[gripper]",
            f'port = "{e["gripper"]["port"]}"',
            "",
            "[ft300]",
            f'port = "{e["ft300"]["port"]}"',
            "",
            "[camera]",
            f'source = "{cam.source}"',
            f"cam_in_flange = {_toml_list(cam.cam_in_flange)}",
            f"part_tag = {{ tag_id = {cam.part_tag.tag_id}, size_m = {cam.part_tag.size_m}, "
            f"body_in_tag = {_toml_list(cam.part_tag.body_in_tag)} }}",
            f"hole_tag = {{ tag_id = {cam.hole_tag.tag_id}, size_m = {cam.hole_tag.size_m}, "
            f"body_in_tag = {_toml_list(cam.hole_tag.body_in_tag)} }}",
        ]
        return "\n".join(lines) + "\n"

    # --- faults --------------------------------------------------------------------------
    async def _schedule(self) -> None:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        timed = sorted((f for f in self.faults if f.at_s is not None), key=lambda f: f.at_s or 0)
        waiting = [f for f in self.faults if f.on is not None]
        prev = self._events()
        due: list[tuple[float, Fault]] = [(t0 + (f.at_s or 0.0), f) for f in timed]
        while due or waiting:
            now = loop.time()
            events = self._events()
            for f in list(waiting):
                if f.on is not None and events[f.on] and not prev[f.on]:
                    waiting.remove(f)
                    due.append((now + f.delay_s, f))
            prev = events
            for item in sorted(due, key=lambda x: x[0]):
                if item[0] <= now:
                    due.remove(item)
                    self._fire(item[1], now - t0)
            await asyncio.sleep(EVENT_POLL_S)

    def _events(self) -> dict[str, bool]:
        s = self.world.snapshot()
        return {
            "part_grasped": s.part_grasped,
            "part_released": not s.part_grasped,
            "part_dropped": s.part_dropped,
            "part_inserted": s.part_inserted,
        }

    def _fire(self, fault: Fault, at: float) -> None:
        getattr(self._targets[fault.device], fault.hook)(**fault.args)
        self.fired.append((at, fault))
        if self._fired_event is not None:
            self._fired_event.set()


def _pose6(t: Any) -> tuple[float, float, float, float, float, float]:
    p = [float(x) for x in matrix_to_pose(t)]
    return (p[0], p[1], p[2], p[3], p[4], p[5])


def _toml_list(xs: Any) -> str:
    return "[" + ", ".join(f"{float(x):.9g}" for x in xs) + "]"
