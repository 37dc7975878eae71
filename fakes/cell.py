"""The simulated cell: every device fake around one MuJoCo world, on loopback and ptys.

``SimCell`` starts the world's real-time stepping thread, then the UR controller fake (TCP),
the 2F gripper and FT 300 fakes (pseudo-terminals) and the webcam fake (HTTP MJPEG), all
holding the same :class:`MujocoWorld`. Drivers meet them only on the wire: ``endpoints()``
and ``cell_config_toml()`` say where.

Faults are scheduled from a TOML file (``--faults``; ``sdi_hw.fakes.faults``): each entry at a
time after start, on a world event or on the entry of one of the executive's states, calling one
of a fake's public fault hooks. The cell's control channel (``sdi_hw.fakes.cell_control``, its
endpoint ``control``) takes the run's state changes and drives the hooks live.
"""

from __future__ import annotations

import asyncio
import shutil
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from sdi_hw.config import load_scenario
from sdi_hw.config.camera import CameraConfig, Intrinsics, TagLayout
from sdi_hw.errors import ConfigError
from sdi_hw.fakes.cell_control import HOST as CONTROL_HOST
from sdi_hw.fakes.cell_control import ControlServer
from sdi_hw.fakes.faults import DEVICES, Fault, FaultScheduler, Fired
from sdi_hw.fakes.perturb import CellTruth, draw_truth, nominal_of
from sdi_hw.fakes.robotiq.ft300_fake import DEFAULT_BIAS, NOISE, FakeFT300
from sdi_hw.fakes.robotiq.gripper_fake import FakeGripper
from sdi_hw.fakes.ur.cli import STANDARD
from sdi_hw.fakes.ur.controller import FakeURController
from sdi_hw.fakes.ur.models import DEFAULT_MODEL
from sdi_hw.fakes.variation import Variation
from sdi_hw.fakes.webcam.fake import WebcamFake
from sdi_hw.fakes.webcam.render import RenderSettings
from sdi_hw.fakes.webcam.scene import camera_facing, flange_for_camera
from sdi_hw.fakes.world.contact import load_contact_params
from sdi_hw.fakes.world.mujoco_world import MujocoWorld
from sdi_hw.fakes.world.scene import CellLayout
from sdi_hw.geometry import invert, matrix_to_pose, pose_to_matrix, se3

WEBCAM_FPS = 15.0
#: Where the hand's camera looks from for each tag (distance m, tilt and azimuth deg about the
#: tag's normal; ``fakes.webcam.scene.camera_facing``): the part's tag at 0.35 m from above its
#: face, the hole's at 0.4 m; both were read within 0.3 mm in ``tests/test_world_tags.py``.
VIEWS: dict[str, tuple[float, float, float]] = {
    "part": (0.35, 20.0, 180.0),
    "hole": (0.4, 30.0, 30.0),
}
#: The camera's distance from the calibration board at ``SimCell.board_view_pose`` (m).
BOARD_VIEW_M = 0.41
#: Height the held part's lower tip keeps above the hole's rim at the hole's view pose (m).
HOLE_VIEW_CLEARANCE_M = 0.01
#: The FT 300 stream watchdog the simulated cell's configuration asks for (s): 25 frames.
SIM_FT_STALE_S = 0.25
#: The UR control program's heartbeat watchdog in the simulated cell's configuration (s).
SIM_WATCHDOG_S = 1.0
#: The controller events ``final_report`` passes on (motions, stops, safety).
REPORTED_UR_EVENTS = frozenset(
    {"motion_start", "motion_end", "decel_start", "at_rest", "protective_stop", "estop", "watchdog"}
)


class SimCell:
    """The whole simulated cell. ``await start()`` → endpoints; ``await stop()``.

    ``perturb``: a seed; the cell's calibrated quantities are then drawn away from their
    nominal values (``fakes.perturb``, kept in ``truth``) and every fake emits the truth,
    while ``cell_config_toml`` keeps the nominal values (a cell before calibration).
    """

    def __init__(
        self,
        scenario: str = "card",
        *,
        faults: list[Fault] | None = None,
        layout: CellLayout | None = None,
        intrinsics: Intrinsics | None = None,
        webcam_fps: float = WEBCAM_FPS,
        variation: Variation | None = None,
        perturb: int | None = None,
        model: str = DEFAULT_MODEL,
        stable_serial_paths: bool = False,
        host: str | None = None,
    ) -> None:
        self.scenario = load_scenario(scenario)
        self.variation = v = variation or Variation()
        world_sc = self.scenario if variation is None else v.world_scenario(self.scenario.name)
        world_layout = v.layout(layout) if variation else layout
        self.intrinsics = intrinsics or Intrinsics()
        nominal_layout = world_layout or CellLayout()
        self._nominal_cam = nominal_layout.cam_in_flange
        params = load_contact_params()
        self.nominal = nominal_of(self.scenario, nominal_layout, self.intrinsics, params)
        #: The perturbed cell's true values (None: the nominal cell).
        self.truth: CellTruth | None = None
        if perturb is not None:
            self.truth = draw_truth(perturb, self.nominal)
            world_layout = self.truth.layout(nominal_layout)
        t = self.truth
        arm = v.arm_error() if variation else None
        self.world = MujocoWorld(world_sc, layout=world_layout, params=params, arm_error=arm)
        # ``host``: the arm on a real controller's ports at that (loopback) address, for
        # clients that dial fixed ports (ur_rtde); else on OS-chosen ports of 127.0.0.1.
        self.ur = (
            FakeURController(self.world, model=model)
            if host is None
            else FakeURController(self.world, model=model, host=host, ports=dict(STANDARD))
        )
        #: The joints the arm starts at (written to the cell file as ``[poses].home``).
        self.start_q = [float(v) for v in self.ur.q]
        # Stable paths for the serial devices (as udev's symlinks on a real cell): a replugged
        # fake's new pty keeps the path the drivers were given (the fault campaign's retries).
        self._link_dir = Path(tempfile.mkdtemp(prefix="sdi-sim-")) if stable_serial_paths else None
        self.gripper = FakeGripper(
            self.world,
            link=None if self._link_dir is None else self._link_dir / "gripper",
            model=self.scenario.gripper.model,
            stroke_line=None if t is None else (t.open_mm, t.mm_per_count),
        )
        self.ft300 = FakeFT300(
            self.world,
            link=None if self._link_dir is None else self._link_dir / "ft300",
            bias=DEFAULT_BIAS if t is None else t.ft_bias,
            noise=tuple(x * v.ft_noise_scale for x in NOISE),
            seed=v.seed,
        )
        settings = replace(
            RenderSettings.from_intrinsics(self.intrinsics if t is None else t.intrinsics),
            noise_sigma=v.camera_noise,
        )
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
        self.scheduler = FaultScheduler(self.faults, self._call_hook, self._events)
        self.control = ControlServer(self.scheduler, self, DEVICES)
        self._scheduler: asyncio.Task[None] | None = None

    @property
    def fired(self) -> list[Fired]:
        """Every fault hook called so far (scheduled or through the control channel)."""
        return self.scheduler.fired

    def hooks(self, device: str) -> list[str]:
        """The public fault hooks a faults file may name for ``device``."""
        t = self._targets[device]
        return sorted(n for n in dir(t) if not n.startswith("_") and callable(getattr(t, n)))

    def world_flags(self) -> dict[str, Any]:
        """The world's outcome flags now and the fingers' opening (the control channel's)."""
        s = self.world.snapshot()
        return {
            "part_grasped": bool(s.part_grasped),
            "part_dropped": bool(s.part_dropped),
            "part_inserted": bool(s.part_inserted),
            "opening_mm": float(self.world.finger_opening()) * 1000,
        }

    async def start(self) -> dict[str, Any]:
        if self._link_dir is not None:
            self._link_dir.mkdir(exist_ok=True)
        self.world.start()
        try:
            ur_ports = await self.ur.start()
            gripper_port = await self.gripper.start()
            ft_port = await self.ft300.start()
            self.webcam.start()
            control_port = await self.control.start()
        except BaseException:
            await self.stop()
            raise
        self._endpoints = {
            "ur": dict(ur_ports),
            "gripper": {"port": gripper_port},
            "ft300": {"port": ft_port},
            "webcam": {"url": self.webcam.url},
            "control": {"host": CONTROL_HOST, "port": control_port},
        }
        if any(f.on_state is None for f in self.faults):
            self._scheduler = asyncio.create_task(self.scheduler.run(), name="sim-faults")
        return self._endpoints

    async def stop(self) -> None:
        """Stop everything that started, in reverse order (idempotent)."""
        if self._scheduler is not None:
            self._scheduler.cancel()
            await asyncio.gather(self._scheduler, return_exceptions=True)
            self._scheduler = None
        self.scheduler.cancel()
        await self.control.stop()
        self.webcam.stop()
        await self.ft300.stop()
        await self.gripper.stop()
        await self.ur.stop()
        self.world.stop()
        if self._link_dir is not None:
            shutil.rmtree(self._link_dir, ignore_errors=True)

    async def __aenter__(self) -> SimCell:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    async def wait_fired(self, n: int) -> None:
        """Until ``n`` faults have fired (wrap in ``asyncio.timeout``)."""
        event = self.scheduler.fired_event
        while len(self.fired) < n:
            event.clear()
            await event.wait()

    def endpoints(self) -> dict[str, Any]:
        return dict(self._endpoints)

    def part_body_in_part(self) -> np.ndarray:
        """The executive's part frame (``docs/executive.md``: origin at the middle of the top
        edge, x the outward normal of the face finger #1 holds, z up the part) in the world's
        part frame (origin at the lower tip, the tagged face finger #1 holds is its -x face):
        half a turn about z, one part length up."""
        length = float(self.world.scene.part_dims_m[2])
        return se3(np.diag([-1.0, -1.0, 1.0]), (0.0, 0.0, length))

    def view_poses(self) -> dict[str, np.ndarray]:
        """Flange poses (base frame) from which the hand's camera sees each tag whole: the
        part's tag faces sideways (look from beside and above it), the hole's faces up."""
        t_flange_cam = self.world.scene.layout.cam_in_flange
        bodies = {b.name: b for b in self.world.tagged_bodies()}
        out = {}
        for name, (dist, tilt, azimuth) in VIEWS.items():
            if name == "hole":
                dist = max(dist, self.hole_view_distance(tilt))
            cam = camera_facing(
                bodies[name].t_base_tag, dist, tilt_deg=tilt, azimuth_deg=azimuth, roll_deg=10
            )
            out[name] = flange_for_camera(cam, t_flange_cam)
        return out

    def board_view_pose(self) -> np.ndarray:
        """A flange pose (base frame) with the camera straight over the calibration board,
        ``BOARD_VIEW_M`` away: where an operator jogs the arm before ``sdi calibrate camera``
        or ``hand-eye`` (tests and benches stand in for the operator with it)."""
        board = self.world.boards()[0]
        cam = camera_facing(board.t_base_board, BOARD_VIEW_M)
        return flange_for_camera(cam, self.world.scene.layout.cam_in_flange)

    def hole_view_distance(self, tilt_deg: float) -> float:
        """The least camera distance from the hole's tag at which the part held in the hand
        stays above the rim (m).

        The camera looks along the tool axis, so the held part points at the tag: its lower
        tip is up to ``TCP z - camera z + part length`` ahead of the camera (held
        anywhere along its length), and off the optical axis by the camera's offset from the
        tool axis. At 0.4 m the 385 mm container lid went 0.1 m into the cell (a protective
        stop in locate_hole); the shorter parts keep the 0.4 m of ``VIEWS``.
        """
        t_flange_cam = self.world.scene.layout.cam_in_flange
        ahead = float(self.world.scene.t_flange_tcp[2, 3] - t_flange_cam[2, 3])
        ahead += float(self.world.scene.part_dims_m[2])
        side = float(np.linalg.norm(t_flange_cam[:2, 3]))
        tilt = np.radians(tilt_deg)
        return ahead + (HOLE_VIEW_CLEARANCE_M + side * np.sin(tilt)) / np.cos(tilt)

    def final_report(self) -> dict[str, Any]:
        """Ground truth at the end (for ``sdi run`` on the simulated cell): the world's outcome
        flags and the UR controller's motion events, ``t`` on the system's monotonic clock (the
        same clock in every process, so a client can compare its own times with them)."""
        s = self.world.snapshot()
        stats = self.world.stats()
        events = [
            {"t": e.t, "kind": e.kind, "detail": {k: v for k, v in e.detail.items() if _plain(v)}}
            for e in self.ur.log.rare
            if e.kind in REPORTED_UR_EVENTS
        ]
        tcp = self.world.tool_pose() @ self.world.scene.t_flange_tcp
        part = self.world.part_pose()
        return {
            "stopped": True,
            "world": {
                "part_inserted": bool(s.part_inserted),
                "part_dropped": bool(s.part_dropped),
                "part_grasped": bool(s.part_grasped),
                # Why it was not inserted, from the contacts over the run (``world.causes``).
                **self.world.cause_report(bool(s.part_inserted), bool(s.part_dropped)),
                # The part's frame (lower tip) in the physical TCP's frame: how it sits in the
                # hand at the end.
                "part_in_tcp": [float(v) for v in matrix_to_pose(invert(tcp) @ part)],
            },
            "ur_events": events,
            # Every fault hook called (``t`` monotonic, ``state`` the executive's then).
            "faults_fired": self.scheduler.fired_json(),
            # The arm's positioning error as the world applied it (None: none drawn).
            "arm_error": None if self.world.arm_error is None else self.world.arm_error.report(),
            # How well the simulated cell kept real time on this host (a real cell's devices
            # run on their own CPUs): the FT 300's longest gap between frames, the controller's
            # longest stall (cycles it could not run in time), the world's re-anchorings.
            "host": {
                "ft300_longest_gap_s": float(self.ft300.longest_gap_s),
                "ur_longest_stall_s": float(self.ur.longest_stall_s),
                "ur_skipped_cycles": int(self.ur.skipped_cycles),
                "world_overruns": int(stats.overruns),
                "world_max_step_s": float(stats.max_step_s),
            },
        }

    def camera_config(self) -> CameraConfig:
        """The camera driver's config for this cell: tag layouts and hand-eye from the world."""
        scene, lay = self.world.scene, self.world.scene.layout
        return CameraConfig(
            source=self.webcam.url,
            intrinsics=self.intrinsics,
            cam_in_flange=_pose6(self._nominal_cam),
            part_tag=TagLayout(
                tag_id=lay.part_tag_id,
                size_m=lay.part_tag_size_m,
                body_in_tag=_pose6(invert(scene.t_part_tag) @ self.part_body_in_part()),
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
        b = self.world.scene.layout.board
        lines = [
            "# Written by `sdi sim`: the drivers' cell configuration for the simulated cell.",
            "# On hardware only these endpoints (and calibration) change.",
            f'scenario = "{self.scenario.name}"',
            "# The simulated cell's control channel: the run relays its states there (faults",
            "# keyed to a state, docs/world.md). A real cell has none: leave it out.",
            f'sim_control = "{e["control"]["host"]}:{e["control"]["port"]}"',
            "",
            "[ur]",
            f'host = "{self.ur.host}"',
            f'model = "{self.ur.model.name}"',
            f"rtde_port = {ur['rtde']}",
            f"primary_port = {ur['primary']}",
            f"secondary_port = {ur['secondary']}",
            f"realtime_port = {ur['realtime']}",
            f"dashboard_port = {ur['dashboard']}",
            f"payload_kg = {self.nominal.payload_kg}",
            "# The control program's heartbeat watchdog: the drivers share the CPU with the",
            "# simulated cell: a few hundred ms of scheduling gap is no dead PC (default 0.1 s).",
            f"watchdog_s = {SIM_WATCHDOG_S}",
            # The executive's TCP: the midpoint of the fingertips, along the flange's z.
            f"tcp = {_toml_list([*self.nominal.tcp_m, 0.0, 0.0, 0.0])}",
            "",
            "[gripper]",
            f'port = "{e["gripper"]["port"]}"',
            "",
            "[ft300]",
            f'port = "{e["ft300"]["port"]}"',
            "# The simulated cell shares the CPU with the drivers (2 cores here): the stream may",
            "# pause for a few frames, which on a real cell's own PC it does not (default 30 ms).",
            f"stale_after_s = {SIM_FT_STALE_S}",
            "",
            "[camera]",
            f'source = "{cam.source}"',
            f"cam_in_flange = {_toml_list(cam.cam_in_flange)}",
            f"part_tag = {{ tag_id = {cam.part_tag.tag_id}, size_m = {cam.part_tag.size_m}, "
            f"body_in_tag = {_toml_list(cam.part_tag.body_in_tag)} }}",
            f"hole_tag = {{ tag_id = {cam.hole_tag.tag_id}, size_m = {cam.hole_tag.size_m}, "
            f"body_in_tag = {_toml_list(cam.hole_tag.body_in_tag)} }}",
            "# The ChArUco board on the table (sdi calibrate camera, hand-eye): as printed.",
            f"board = {{ squares_x = {b.squares_x}, squares_y = {b.squares_y}, square_m = "
            f'{b.square_m}, marker_m = {b.marker_m}, dictionary = "{b.dictionary}" }}',
            "",
            "# The hand camera's view poses (on a real cell: `sdi teach view_part`, ...): here",
            "# computed from the tags' places, so no joints.",
            "[poses]",
        ]
        tcp = [*self.nominal.tcp_m, 0.0, 0.0, 0.0]
        t_flange_tcp = pose_to_matrix(tcp)
        for body, flange in self.view_poses().items():
            pose = matrix_to_pose(flange @ t_flange_tcp)
            lines.append(
                f"view_{body} = {{ tcp_pose = {_toml_list(pose)}, tcp_offset = {_toml_list(tcp)} }}"
            )
        # Where the arm starts, clear of the fixtures: every run starts there.
        home = matrix_to_pose(self.ur.kinematics.forward(self.start_q) @ t_flange_tcp)
        lines.append(
            f"home = {{ tcp_pose = {_toml_list(home)}, joints = {_toml_list(self.start_q)}, "
            f"tcp_offset = {_toml_list(tcp)} }}"
        )
        return "\n".join(lines) + "\n"

    # --- faults --------------------------------------------------------------------------
    def _events(self) -> dict[str, bool]:
        s = self.world.snapshot()
        return {
            "part_grasped": s.part_grasped,
            "part_released": not s.part_grasped,
            "part_dropped": s.part_dropped,
            "part_inserted": s.part_inserted,
        }

    def _call_hook(self, fault: Fault) -> None:
        getattr(self._targets[fault.device], fault.hook)(**fault.args)


def _pose6(t: Any) -> tuple[float, float, float, float, float, float]:
    p = [float(x) for x in matrix_to_pose(t)]
    return (p[0], p[1], p[2], p[3], p[4], p[5])


def _plain(v: Any) -> bool:
    return isinstance(v, str | int | float | bool)


def _toml_list(xs: Any) -> str:
    return "[" + ", ".join(f"{float(x):.9g}" for x in xs) + "]"
