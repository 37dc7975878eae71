"""The cell's physics: a MuJoCo world behind every fake (implements ``CellWorld``).

The UR fake's commanded flange pose drives a mocap body; a soft weld pulls the gripper after it
(the tool is never teleported). The 2F fake's opening drives a position servo on the two finger
pads, with the 2F-85's force limit and speed. The FT 300 fake reads the wrench that the physics
transmits through the sensor site between the flange and the tool. Contacts between pads, part,
holder and hole are MuJoCo's, with the scenario's friction per surface.

Two ways to run:

- real time: :meth:`MujocoWorld.start` steps in its own thread on absolute deadlines
  (one step per ``timestep_s``), handing the latest state over under a lock; every
  ``CellWorld`` call only copies under that lock, so the event loop never waits on physics;
- manual: :meth:`MujocoWorld.step_for` advances the world in the caller's thread as fast as
  it can (tests drive the world directly this way).

This module applies the commands and steps; the rest is in modules of their own: the input
checks (``inputs``), the set-point's rate limit (``mocap``), the stepping thread (``stepping``),
reading ``MjData`` (``readout``) and the part's verdicts (``verdicts``).
"""

from __future__ import annotations

import threading
import time
from typing import Self

import mujoco
import numpy as np

from sdi_hw.config import Scenario, load_scenario
from sdi_hw.fakes.world.arm_error import ArmError, ArmErrorSpec
from sdi_hw.fakes.world.base import Array, PrintedBoard, TaggedBody, WorldSnapshot
from sdi_hw.fakes.world.causes import EVERY_STEPS, CauseTracker, Sample
from sdi_hw.fakes.world.contact import ContactParams, load_contact_params
from sdi_hw.fakes.world.errors import WorldError, WorldInputError, WorldUnstable
from sdi_hw.fakes.world.inputs import check_opening, check_pose
from sdi_hw.fakes.world.mocap import MOCAP_MAX_RATE_RAD_S, MOCAP_MAX_SPEED_M_S, mat_quat, toward
from sdi_hw.fakes.world.readout import Readout
from sdi_hw.fakes.world.scene import CellLayout, Scene, build_scene
from sdi_hw.fakes.world.stepping import Stepper, StepStats
from sdi_hw.fakes.world.verdicts import GraspTracker, PartVerdicts
from sdi_hw.geometry import invert

__all__ = [
    "MujocoWorld",
    "StepStats",
    "WorldError",
    "WorldInputError",
    "WorldUnstable",
]

#: Pad friction while a slip fault is on: low enough that the part's weight pulls it out.
SLIP_FRICTION = 1e-4
#: ``knock_part_out``: the part lands this far (m) beyond the pocket's wall, and a fifth of it
#: above the wall's top.
KNOCK_MARGIN_M = 0.005


class MujocoWorld:
    """The simulated cell's physics; thread-safe, implements :class:`..base.CellWorld`."""

    def __init__(
        self,
        scenario: Scenario | str = "card",
        *,
        layout: CellLayout | None = None,
        params: ContactParams | None = None,
        arm_error: ArmErrorSpec | None = None,
    ) -> None:
        sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
        self.scene: Scene = build_scene(sc, params or load_contact_params(), layout)
        self.model = mujoco.MjModel.from_xml_string(self.scene.xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._dt = float(m.opt.timestep)
        name = mujoco.mj_name2id
        self._mocap = int(m.body_mocapid[name(m, mujoco.mjtObj.mjOBJ_BODY, "flange_mocap")])
        self._g_pad1 = name(m, mujoco.mjtObj.mjOBJ_GEOM, "pad1")
        self._g_pad2 = name(m, mujoco.mjtObj.mjOBJ_GEOM, "pad2")
        self._g_part = name(m, mujoco.mjtObj.mjOBJ_GEOM, "part")
        self._q_pad1 = int(m.jnt_qposadr[name(m, mujoco.mjtObj.mjOBJ_JOINT, "pad1")])
        self._q_pad2 = int(m.jnt_qposadr[name(m, mujoco.mjtObj.mjOBJ_JOINT, "pad2")])
        j_part = name(m, mujoco.mjtObj.mjOBJ_JOINT, "part_free")
        self._q_part, self._v_part = int(m.jnt_qposadr[j_part]), int(m.jnt_dofadr[j_part])
        j_spring = name(m, mujoco.mjtObj.mjOBJ_JOINT, "spring_plate")
        self._q_spring = None if j_spring < 0 else int(m.jnt_qposadr[j_spring])
        self._read = Readout(m, self.scene)
        #: The part's verdicts (geometry on this scene): inserted, dropped, placed, ...
        self.verdicts = PartVerdicts(self.scene)
        # The hole's geoms (its body and the spring terminal's, below it): contact G's state.
        b_hole = name(m, mujoco.mjtObj.mjOBJ_BODY, "hole")
        self._hole_geoms = [g for g in range(m.ngeom) if m.body_rootid[m.geom_bodyid[g]] == b_hole]
        self._is_hole = np.zeros(m.ngeom, dtype=bool)
        self._is_hole[self._hole_geoms] = True
        self._grasp = GraspTracker(
            self.verdicts, self._dt, self._g_part, self._g_pad1, self._g_pad2, self._is_hole
        )
        self._hole_names = {
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in self._hole_geoms
        }
        self._t_hole_base = invert(self.scene.t_base_hole)
        #: Why a part was not inserted (``causes``), sampled every ``EVERY_STEPS`` steps.
        self.causes = CauseTracker()
        self._steps = 0
        fingers = self.scene.params.fingers
        self._max_open = self.scene.scenario.gripper.max_opening_mm / 1000
        self._min_speed, self._max_speed = fingers.min_speed_m_s, fingers.max_speed_m_s
        self._max_force = fingers.max_force_n

        # Inputs (written by any thread under the lock, applied by the stepping thread).
        self._lock = threading.Lock()
        self._stepped = threading.Condition(self._lock)
        self._cmd_flange = self.scene.t_base_flange_home.copy()
        #: Where the mocap body is (stepping thread only): the command, rate-limited.
        self._mocap_flange = self._cmd_flange.copy()
        self._cmd_opening = self._max_open
        self._cmd_speed = fingers.default_speed_m_s
        self._cmd_force = fingers.max_force_n
        self._setpoint = self._max_open  # the servo's ramped set-point (stepping thread only)
        #: The arm's positioning error on the physical flange (None: it goes where told).
        self.arm_error = None if arm_error is None else ArmError(arm_error)

        d = self.data
        d.qpos[self._q_pad1] = d.qpos[self._q_pad2] = self._max_open / 2
        d.ctrl[0] = self._max_open
        d.mocap_pos[self._mocap] = self._mocap_flange[:3, 3]
        d.mocap_quat[self._mocap] = mat_quat(self._mocap_flange[:3, :3])
        mujoco.mj_forward(m, d)

        # Published state (written after each step under the lock).
        self._slip_requested = False
        self._slipping: tuple[float, float] | None = None  # pads' friction to restore
        self._knock: Array | None = None  # a shift of the part (base frame, m) to apply
        self._stepper = Stepper(self._step_once, self._dt, self._stepped)
        self._publish()

    # --- CellWorld: inputs -------------------------------------------------------------------
    def set_flange_pose(self, t_base_flange: Array) -> None:
        t = check_pose(t_base_flange)
        with self._lock:
            self._cmd_flange = t
            if self.arm_error is not None:
                self.arm_error.commanded(self._pub_time)

    def flange_pose(self) -> Array:
        with self._lock:
            return self._cmd_flange.copy()

    def set_finger_target(self, opening_m: float) -> None:
        o = check_opening(opening_m)
        with self._lock:
            self._cmd_opening = float(np.clip(o, 0.0, self._max_open))

    def finger_opening(self) -> float:
        with self._lock:
            return self._pub_opening

    def finger_setpoint(self) -> float:
        with self._lock:
            return self._pub_setpoint

    # --- CellWorld: outputs ------------------------------------------------------------------
    def wrist_wrench(self) -> Array:
        with self._lock:
            return self._pub_wrench.copy()

    def camera_pose(self) -> Array:
        with self._lock:
            return self._pub_tool @ self.scene.layout.cam_in_flange

    def tagged_bodies(self) -> list[TaggedBody]:
        lay = self.scene.layout
        with self._lock:
            part_tag = self._pub_part @ self.scene.t_part_tag
        hole_tag = self.scene.t_base_hole @ self.scene.t_hole_tag
        return [
            TaggedBody("part", lay.part_tag_id, lay.part_tag_size_m, part_tag),
            TaggedBody("hole", lay.hole_tag_id, lay.hole_tag_size_m, hole_tag),
        ]

    def boards(self) -> list[PrintedBoard]:
        return [PrintedBoard("board", self.scene.layout.board, self.scene.t_base_board)]

    def snapshot(self) -> WorldSnapshot:
        with self._lock:
            part = self._pub_part.copy()
            pairs = self._pub_pairs.copy()
            time_s = self._pub_time
            t_base_flange = self._cmd_flange.copy()
            opening = self._pub_opening
            wrench = self._pub_wrench.copy()
            grasped, slipped = self._pub_grasped, self._pub_slipped
        inserted, dropped = self.verdicts.outcome(part, grasped, slipped)
        return WorldSnapshot(
            time_s=time_s,
            t_base_flange=t_base_flange,
            finger_opening_m=opening,
            wrench_sensor=wrench,
            t_base_part=part,
            part_grasped=grasped,
            part_inserted=inserted,
            part_dropped=dropped,
            contacts=self._read.pair_names(pairs),
        )

    # --- extras beyond CellWorld (the 2F fake and fault hooks may use them) -------------------
    def set_finger_speed(self, speed_m_s: float) -> None:
        """The 2F's closing speed (clamped to its 20–150 mm/s)."""
        with self._lock:
            self._cmd_speed = float(np.clip(speed_m_s, self._min_speed, self._max_speed))

    def set_finger_force(self, force_n: float) -> None:
        """The 2F's grip force limit (clamped to 0–235 N)."""
        with self._lock:
            self._cmd_force = float(np.clip(force_n, 0.0, self._max_force))

    def set_pad_friction(self, mu_a: float | None = None, mu_b: float | None = None) -> None:
        """Change a pad's friction (a fault hook: an oily finger makes the part slip)."""
        with self._lock:
            if mu_a is not None:
                self.model.geom_friction[self._g_pad1, 0] = max(float(mu_a), 1e-6)
            if mu_b is not None:
                self.model.geom_friction[self._g_pad2, 0] = max(float(mu_b), 1e-6)

    def slip_part(self) -> None:
        """The part slips out of the fingers (the 2F fake's fault hook): both pads lose their
        friction until the grasp is lost, then get it back."""
        with self._lock:
            self._slip_requested = True

    def knock_part_out(self, dy_m: float | None = None) -> None:
        """The part is knocked out of its pocket (a fault hook, for the verified end: fire it
        ``on = "part_released"``): at the next step it is lifted over the pocket's +y wall
        and laid on the wall's top, as it lay, at rest. ``dy_m``: how far across (hole frame;
        default half the pocket's and half the part's width, and 5 mm)."""
        _, w_h, depth = self.scene.hole_dims_m
        _, w_p, _ = self.scene.part_dims_m
        dy = (w_h + w_p) / 2 + KNOCK_MARGIN_M if dy_m is None else float(dy_m)
        hole = self.scene.t_base_hole[:3, :3]
        shift = hole @ np.array([0.0, dy, depth + KNOCK_MARGIN_M / 5])
        with self._lock:
            self._knock = shift

    def part_pose(self) -> Array:
        """Ground truth: the part frame (lower tip centre, z along the length) in base."""
        with self._lock:
            return self._pub_part.copy()

    def tool_pose(self) -> Array:
        """Ground truth: where the physics has the flange (it lags the command slightly)."""
        with self._lock:
            return self._pub_tool.copy()

    def hole_pose(self) -> Array:
        """The hole frame: origin at G, x along the floor, z out of the hole."""
        return self.scene.t_base_hole.copy()

    def spring_compression(self) -> float | None:
        """Ground truth: how far the receptacle's spring terminal is pushed in from its rest
        stop (m); None when the hole has none (``scene.SpringTerminal``)."""
        if self._q_spring is None:
            return None
        with self._lock:
            return -float(self.data.qpos[self._q_spring])

    def contact_forces(self) -> dict[str, Array]:
        """Ground truth: the summed contact force (base frame, N) on the part per other geom."""
        with self._lock:
            return {k: v.copy() for k, v in self._pub_part_forces.items()}

    def cause_report(self, inserted: bool, dropped: bool = False) -> dict[str, object]:
        """The failure's physical cause and the events' first times (``causes``)."""
        with self._lock:
            return self.causes.report(inserted, dropped)

    def stats(self) -> StepStats:
        with self._lock:
            return self._stepper.stats()

    # --- running -------------------------------------------------------------------------------
    @property
    def timestep_s(self) -> float:
        return self._dt

    def step_for(self, seconds: float) -> None:
        """Manual mode: advance the world by ``seconds`` of simulated time, as fast as it goes."""
        if self._stepper.running:
            raise WorldError("step_for() is for manual mode; the world is stepping in real time")
        for _ in range(max(1, round(seconds / self._dt))):
            self._step_once()

    def start(self) -> None:
        """Real-time mode: step in a daemon thread on absolute deadlines until :meth:`stop`."""
        self._stepper.start()

    def stop(self) -> None:
        """Stop the stepping thread (idempotent); re-raise what killed it, if anything."""
        self._stepper.stop()

    def wait_steps(self, n: int, timeout_s: float) -> bool:
        """Block (a thread, not the loop) until ``n`` more steps ran; False on timeout."""
        return self._stepper.wait_steps(n, timeout_s)

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # --- internals -----------------------------------------------------------------------------
    def _step_once(self) -> None:
        m, d = self.model, self.data
        with self._lock:
            cmd = self._cmd_flange
            target, speed, force = self._cmd_opening, self._cmd_speed, self._cmd_force
            slip, self._slip_requested = self._slip_requested, False
            if slip and self._slipping is None:
                f = m.geom_friction
                self._slipping = (float(f[self._g_pad1, 0]), float(f[self._g_pad2, 0]))
                f[self._g_pad1, 0] = f[self._g_pad2, 0] = SLIP_FRICTION
            elif self._slipping is not None and not self._grasp.grasped:
                m.geom_friction[self._g_pad1, 0], m.geom_friction[self._g_pad2, 0] = self._slipping
                self._slipping = None
            knock, self._knock = self._knock, None
        if knock is not None:
            d.qpos[self._q_part : self._q_part + 3] += knock
            d.qvel[self._v_part : self._v_part + 6] = 0.0
        if self.arm_error is not None:  # where the physical flange goes (not where told)
            cmd = cmd.copy()
            cmd[:3, 3] += self.arm_error.step(self._dt)
        if cmd is not self._mocap_flange and not np.array_equal(cmd, self._mocap_flange):
            # the set-point follows the command no faster than the arm can (MOCAP_MAX_*)
            self._mocap_flange = toward(
                self._mocap_flange,
                cmd,
                MOCAP_MAX_SPEED_M_S * self._dt,
                MOCAP_MAX_RATE_RAD_S * self._dt,
                self.scene.t_flange_tcp,
            )
            d.mocap_pos[self._mocap] = self._mocap_flange[:3, 3]
            d.mocap_quat[self._mocap] = mat_quat(self._mocap_flange[:3, :3])
        step = speed * self._dt
        self._setpoint += float(np.clip(target - self._setpoint, -step, step))
        d.ctrl[0] = self._setpoint
        m.actuator_forcerange[0] = (-force, force)
        before = d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
        t0 = time.perf_counter()
        mujoco.mj_step(m, d)
        elapsed = time.perf_counter() - t0
        if d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number != before:
            raise WorldUnstable(f"MuJoCo reset the simulation at t={d.time:.3f} s (bad qacc)")
        self._publish(elapsed)

    def _publish(self, elapsed: float | None = None) -> None:
        """Copy what the fakes read out of ``data`` into the hand-over slots."""
        d, r = self.data, self._read
        wrench = r.wrench(d)
        tool = r.tool(d)
        part = r.part(d)
        opening = float(d.qpos[self._q_pad1] + d.qpos[self._q_pad2])
        pairs = r.touching(d)
        self._grasp.update(pairs, opening, self._setpoint, part)
        forces = r.part_forces(d)
        self._steps += 1
        if self._steps % EVERY_STEPS == 0:
            self._sample_causes(pairs, part, forces)
        with self._stepped:
            self._pub_wrench = wrench
            self._pub_tool = tool
            self._pub_part = part
            self._pub_opening = opening
            self._pub_setpoint = self._setpoint
            self._pub_pairs = pairs
            self._pub_grasped = self._grasp.grasped
            self._pub_slipped = self._grasp.slipped
            self._pub_time = float(d.time)
            self._pub_part_forces = forces
            if elapsed is not None:
                self._stepper.counted(elapsed)

    def _sample_causes(self, pairs: Array, part: Array, forces: dict[str, Array]) -> None:
        touches = bool(self._is_hole[pairs[(pairs == self._g_part).any(axis=1)]].any())
        push = np.zeros(3)
        for k, f in forces.items():
            if k in self._hole_names:
                push += f
        g = self._grasp
        sample = Sample(
            float(self.data.time),
            self._t_hole_base @ part,
            touches,
            float(np.linalg.norm(push)),
            g.grasped,
            g.slipped,
        )
        with self._lock:
            self.causes.update(sample)
