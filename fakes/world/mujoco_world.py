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
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Self

import mujoco
import numpy as np

from sdi_hw.config import Scenario, load_scenario
from sdi_hw.errors import SdiError
from sdi_hw.fakes.world.base import Array, TaggedBody, WorldSnapshot
from sdi_hw.fakes.world.contact import ContactParams, load_contact_params
from sdi_hw.fakes.world.scene import CellLayout, Scene, build_scene
from sdi_hw.geometry import invert

#: If the stepping thread falls this far behind its deadlines (a busy machine), it stops trying
#: to catch up and re-anchors: world time then lags wall time instead of bursting steps.
MAX_LAG_S = 0.05
#: How long :meth:`MujocoWorld.stop` waits for the stepping thread (a step is < 1 ms).
STOP_TIMEOUT_S = 2.0
#: A part is "inserted" when its box lies inside the pocket within this tolerance (m) ...
INSERTED_TOL_M = 0.001
#: ... and its length is within this angle of the floor (rad).
INSERTED_TILT_RAD = np.radians(5.0)
#: The part still "stands in its holder" within these of its home pose (m, rad).
HOME_TOL_M = 0.005
HOME_TILT_RAD = np.radians(10.0)
#: A grasp counts as lost after this long without both pads on the part (s): contacts flicker
#: for a step or two while a pad slides, which is not a drop.
GRASP_LOST_S = 0.05
#: Losing the grasp with the part already in the pocket within this tilt of the floor is the
#: end of the tuck (contact B slides off finger #2's tip), not a slip (rad).
PLACED_TILT_RAD = np.radians(10.0)
#: Opening the hand more than this beyond its last grasping opening is a release, not a slip (m).
RELEASE_MARGIN_M = 0.003
#: Pad friction while a slip fault is on: low enough that the part's weight pulls it out.
SLIP_FRICTION = 1e-4
#: A commanded flange pose whose rotation is this far from orthonormal is rejected.
ROTATION_TOL = 1e-6
#: How fast the mocap body (the physical flange's set-point) may move per unit of *world*
#: time: the UR10's top TCP speed (1 m/s) and its fastest joints' top rate (the wrist's
#: 180 deg/s). A real arm runs its 500 Hz control loop on its own CPU and never jumps; here the
#: controller fake and this world share a busy host's CPU, and after a host stall the command
#: has moved on (the controller fake catches up its clock, the world re-anchors its
#: deadlines) while the physics has not: applied in one step, a 45 deg/s tilt stalled for
#: 0.2 s put the set-point 9 deg away at once, the soft weld yanked the tool after it and the
#: wrist read 50-130 N (protective stops in unwatched moves). Rate-limited (the TCP and the
#: rotation by the same fraction, like a linear move), the tool catches up along a path the
#: arm could have moved; every move within these limits is applied unchanged. Measured
#: (expedited card, direct drive, the command jumping 70.3 -> 61.5 deg in one step): peak
#: wrist force 121 N unlimited, 44 N rate-limited (5 N when tilting without a stall).
MOCAP_MAX_SPEED_M_S = 1.0
MOCAP_MAX_RATE_RAD_S = np.pi


class WorldError(SdiError):
    """The physics world was asked something it cannot do (bad input, wrong mode)."""


class WorldInputError(WorldError, ValueError):
    """A commanded pose or opening is malformed (wrong shape, not finite, not a rotation)."""


class WorldUnstable(WorldError):
    """MuJoCo reported a numerical blow-up (bad accelerations) and reset the simulation."""


@dataclass(frozen=True)
class StepStats:
    """Counters of the stepping, for the bench and the run report."""

    steps: int
    overruns: int
    mean_step_s: float
    max_step_s: float
    realtime: bool


def _check_pose(t: Array) -> Array:
    a = np.asarray(t, dtype=float)
    if a.shape != (4, 4):
        raise WorldInputError(f"flange pose must be a 4x4 matrix, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise WorldInputError("flange pose has non-finite entries")
    # Checked on floats: this runs every cycle of the arm's 500 Hz controller, where a numpy
    # call on a 3×3 costs more than the arithmetic (|RᵀR − I|max, det R, last row 0 0 0 1).
    (x0, y0, z0, _), (x1, y1, z1, _), (x2, y2, z2, _), last = a.tolist()
    ortho = max(
        abs(x0 * x0 + x1 * x1 + x2 * x2 - 1.0),
        abs(y0 * y0 + y1 * y1 + y2 * y2 - 1.0),
        abs(z0 * z0 + z1 * z1 + z2 * z2 - 1.0),
        abs(x0 * y0 + x1 * y1 + x2 * y2),
        abs(x0 * z0 + x1 * z1 + x2 * z2),
        abs(y0 * z0 + y1 * z1 + y2 * z2),
    )
    det = x0 * (y1 * z2 - z1 * y2) - y0 * (x1 * z2 - z1 * x2) + z0 * (x1 * y2 - y1 * x2)
    if ortho > ROTATION_TOL or det < 0 or last != [0.0, 0.0, 0.0, 1.0]:
        raise WorldInputError("flange pose is not a rigid transform (rotation not orthonormal)")
    return a.copy()


def _toward(current: Array, target: Array, max_m: float, max_rad: float, t_tcp: Array) -> Array:
    """The flange pose ``current`` moved toward ``target`` by at most ``max_m`` (the TCP's
    travel, ``t_tcp`` = TCP in flange) and ``max_rad``, both by the same fraction of the way: the
    TCP straight, the rotation about the fixed axis of the remaining turn (as a linear move)."""
    a, b = current @ t_tcp, target @ t_tcp
    dp = b[:3, 3] - a[:3, 3]
    dist = float(np.linalg.norm(dp))
    r_err = b[:3, :3] @ a[:3, :3].T
    angle = float(np.arccos(np.clip((np.trace(r_err) - 1.0) / 2.0, -1.0, 1.0)))
    frac = min(1.0, max_m / max(dist, 1e-12), max_rad / max(angle, 1e-12))
    if frac >= 1.0:
        return target.copy()
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r_err).reshape(9))
    axis = q[1:] / max(float(np.linalg.norm(q[1:])), 1e-12)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    turn = frac * angle
    out = np.eye(4)
    out[:3, :3] = (np.eye(3) + np.sin(turn) * k + (1 - np.cos(turn)) * (k @ k)) @ a[:3, :3]
    out[:3, 3] = a[:3, 3] + frac * dp
    return out @ np.linalg.inv(t_tcp)


def _mat_quat(r: Array) -> Array:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r).reshape(9))
    return q


class MujocoWorld:
    """The simulated cell's physics; thread-safe, implements :class:`..base.CellWorld`."""

    def __init__(
        self,
        scenario: Scenario | str = "card",
        *,
        layout: CellLayout | None = None,
        params: ContactParams | None = None,
    ) -> None:
        sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
        self.scene: Scene = build_scene(sc, params or load_contact_params(), layout)
        self.model = mujoco.MjModel.from_xml_string(self.scene.xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._dt = float(m.opt.timestep)
        name = mujoco.mj_name2id
        self._b_flange = name(m, mujoco.mjtObj.mjOBJ_BODY, "flange")
        self._b_tool = name(m, mujoco.mjtObj.mjOBJ_BODY, "tool")
        self._b_part = name(m, mujoco.mjtObj.mjOBJ_BODY, "part")
        self._t_body_part = np.linalg.inv(self.scene.t_part_body)
        self._mocap = int(m.body_mocapid[name(m, mujoco.mjtObj.mjOBJ_BODY, "flange_mocap")])
        self._g_pad1 = name(m, mujoco.mjtObj.mjOBJ_GEOM, "pad1")
        self._g_pad2 = name(m, mujoco.mjtObj.mjOBJ_GEOM, "pad2")
        self._g_part = name(m, mujoco.mjtObj.mjOBJ_GEOM, "part")
        self._q_pad1 = int(m.jnt_qposadr[name(m, mujoco.mjtObj.mjOBJ_JOINT, "pad1")])
        self._q_pad2 = int(m.jnt_qposadr[name(m, mujoco.mjtObj.mjOBJ_JOINT, "pad2")])
        j_spring = name(m, mujoco.mjtObj.mjOBJ_JOINT, "spring_plate")
        self._q_spring = None if j_spring < 0 else int(m.jnt_qposadr[j_spring])
        self._s_force = int(m.sensor_adr[name(m, mujoco.mjtObj.mjOBJ_SENSOR, "ft_force")])
        self._s_torque = int(m.sensor_adr[name(m, mujoco.mjtObj.mjOBJ_SENSOR, "ft_torque")])
        self._geom_names = [
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, i) for i in range(m.ngeom)
        ]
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

        d = self.data
        d.qpos[self._q_pad1] = d.qpos[self._q_pad2] = self._max_open / 2
        d.ctrl[0] = self._max_open
        d.mocap_pos[self._mocap] = self._mocap_flange[:3, 3]
        d.mocap_quat[self._mocap] = _mat_quat(self._mocap_flange[:3, :3])
        mujoco.mj_forward(m, d)

        # Published state (written after each step under the lock).
        self._slip_requested = False
        self._slipping: tuple[float, float] | None = None  # pads' friction to restore
        self._grasped_now = False
        self._ungrasped_steps = 0
        self._held_opening = 0.0
        self._slipped = False
        self._steps = 0
        self._overruns = 0
        self._step_time_sum = 0.0
        self._step_time_max = 0.0
        self._publish()

        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._error: BaseException | None = None

    # --- CellWorld: inputs -------------------------------------------------------------------
    def set_flange_pose(self, t_base_flange: Array) -> None:
        t = _check_pose(t_base_flange)
        with self._lock:
            self._cmd_flange = t

    def flange_pose(self) -> Array:
        with self._lock:
            return self._cmd_flange.copy()

    def set_finger_target(self, opening_m: float) -> None:
        o = float(opening_m)
        if not np.isfinite(o):
            raise WorldInputError(f"finger opening must be finite, got {opening_m!r}")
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

    def snapshot(self) -> WorldSnapshot:
        with self._lock:
            part = self._pub_part.copy()
            pairs = self._pub_pairs.copy()
            snap = dict(
                time_s=self._pub_time,
                t_base_flange=self._cmd_flange.copy(),
                finger_opening_m=self._pub_opening,
                wrench_sensor=self._pub_wrench.copy(),
                t_base_part=part,
            )
            grasped, slipped = self._pub_grasped, self._pub_slipped
        in_pocket = not grasped and self._in_pocket(part)
        inserted = in_pocket and not slipped
        dropped = not grasped and not inserted and (slipped or not self._at_home(part))
        return WorldSnapshot(
            **snap,
            part_grasped=grasped,
            part_inserted=inserted,
            part_dropped=dropped,
            contacts=self._pair_names(pairs),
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

    def stats(self) -> StepStats:
        with self._lock:
            n = max(self._steps, 1)
            return StepStats(
                steps=self._steps,
                overruns=self._overruns,
                mean_step_s=self._step_time_sum / n,
                max_step_s=self._step_time_max,
                realtime=self._thread is not None,
            )

    # --- running -------------------------------------------------------------------------------
    @property
    def timestep_s(self) -> float:
        return self._dt

    def step_for(self, seconds: float) -> None:
        """Manual mode: advance the world by ``seconds`` of simulated time, as fast as it goes."""
        if self._thread is not None:
            raise WorldError("step_for() is for manual mode; the world is stepping in real time")
        for _ in range(max(1, round(seconds / self._dt))):
            self._step_once()

    def start(self) -> None:
        """Real-time mode: step in a daemon thread on absolute deadlines until :meth:`stop`."""
        if self._thread is not None:
            raise WorldError("the world is already stepping")
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="mujoco-world", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the stepping thread (idempotent); re-raise what killed it, if anything."""
        t, self._thread = self._thread, None
        if t is not None:
            self._stop.set()
            t.join(STOP_TIMEOUT_S)
            if t.is_alive():
                raise WorldError(f"stepping thread did not stop within {STOP_TIMEOUT_S} s")
        if self._error is not None:
            err, self._error = self._error, None
            raise err

    def wait_steps(self, n: int, timeout_s: float) -> bool:
        """Block (a thread, not the loop) until ``n`` more steps ran; False on timeout."""
        with self._stepped:
            goal = self._steps + n
            return self._stepped.wait_for(lambda: self._steps >= goal, timeout_s)

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # --- internals -----------------------------------------------------------------------------
    def _run(self) -> None:
        deadline = time.perf_counter()
        try:
            while not self._stop.is_set():
                self._step_once()
                deadline += self._dt
                now = time.perf_counter()
                if now < deadline:
                    time.sleep(deadline - now)
                elif now - deadline > MAX_LAG_S:
                    with self._lock:
                        self._overruns += 1
                    deadline = now
        except BaseException as exc:  # handed to stop(), which the owner calls
            self._error = exc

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
            elif self._slipping is not None and not self._grasped_now:
                m.geom_friction[self._g_pad1, 0], m.geom_friction[self._g_pad2, 0] = self._slipping
                self._slipping = None
        if cmd is not self._mocap_flange and not np.array_equal(cmd, self._mocap_flange):
            # the set-point follows the command no faster than the arm can (MOCAP_MAX_*)
            self._mocap_flange = _toward(
                self._mocap_flange,
                cmd,
                MOCAP_MAX_SPEED_M_S * self._dt,
                MOCAP_MAX_RATE_RAD_S * self._dt,
                self.scene.t_flange_tcp,
            )
            d.mocap_pos[self._mocap] = self._mocap_flange[:3, 3]
            d.mocap_quat[self._mocap] = _mat_quat(self._mocap_flange[:3, :3])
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
        d = self.data
        wrench = -np.concatenate(
            [
                d.sensordata[self._s_force : self._s_force + 3],
                d.sensordata[self._s_torque : self._s_torque + 3],
            ]
        )
        tool = np.eye(4)
        tool[:3, :3] = d.xmat[self._b_tool].reshape(3, 3)
        tool[:3, 3] = d.xpos[self._b_tool]
        part = self._part_frame()
        opening = float(d.qpos[self._q_pad1] + d.qpos[self._q_pad2])
        ncon = d.ncon
        pairs = np.array(d.contact.geom[:ncon], dtype=int).reshape(-1, 2)
        dist = np.array(d.contact.dist[:ncon])
        pairs = pairs[dist <= 0.0]
        self._track_grasp(pairs, opening)
        with self._stepped:
            self._pub_wrench = wrench
            self._pub_tool = tool
            self._pub_part = part
            self._pub_opening = opening
            self._pub_setpoint = self._setpoint
            self._pub_pairs = pairs
            self._pub_grasped = self._grasped_now
            self._pub_slipped = self._slipped
            self._pub_time = float(d.time)
            self._pub_part_forces = self._part_forces_locked()
            if elapsed is not None:
                self._steps += 1
                self._step_time_sum += elapsed
                self._step_time_max = max(self._step_time_max, elapsed)
                self._stepped.notify_all()

    def _part_frame(self) -> Array:
        """The part frame (lower tip centre) from its body's (at its centre: see scene.py)."""
        body = np.eye(4)
        body[:3, :3] = self.data.xmat[self._b_part].reshape(3, 3)
        body[:3, 3] = self.data.xpos[self._b_part]
        return body @ self._t_body_part

    def _part_forces_locked(self) -> dict[str, Array]:
        m, d = self.model, self.data
        out: dict[str, Array] = {}
        f6 = np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            if c.dist > 0 or self._g_part not in (c.geom1, c.geom2):
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            # Contact frame rows: normal first; the force acts on geom2 along +normal... the
            # force on geom1 is the opposite. We report the force on the part.
            f = c.frame.reshape(3, 3).T @ f6[:3]
            other = c.geom2 if c.geom1 == self._g_part else c.geom1
            sign = -1.0 if c.geom1 == self._g_part else 1.0
            key = self._geom_names[other] or str(other)
            out[key] = out.get(key, np.zeros(3)) + sign * f
        return out

    def _pair_names(self, pairs: Array) -> list[str]:
        names = set()
        for g1, g2 in pairs:
            a, b = sorted((self._geom_names[g1] or str(g1), self._geom_names[g2] or str(g2)))
            names.add(f"{a}-{b}")
        return sorted(names)

    def _track_grasp(self, pairs: Array, opening: float) -> None:
        """Update grasped / slipped (stepping thread): a grasp lost while the hand was not
        opened past its holding opening, before the part lay in the pocket, is a slip --
        latched until the next grasp, so a part that slipped out and happened to fall into
        the hole still counts as dropped, not inserted."""
        on_part = pairs[(pairs == self._g_part).any(axis=1)]
        both = (on_part == self._g_pad1).any() and (on_part == self._g_pad2).any()
        if both:
            self._grasped_now, self._slipped = True, False
            self._ungrasped_steps = 0
            self._held_opening = opening
            return
        if not self._grasped_now:
            return
        self._ungrasped_steps += 1
        if self._ungrasped_steps * self._dt < GRASP_LOST_S:
            return
        self._grasped_now = False
        released = self._setpoint > self._held_opening + RELEASE_MARGIN_M
        part = self._part_frame()
        placed = self._placed(part) or self._tucking(part)
        self._slipped = not (released or placed)

    def _placed(self, t_base_part: Array) -> bool:
        """Within ``PLACED_TILT_RAD`` of the floor with its lower end in the pocket and its
        whole box over the pocket (between the walls, on or above the floor): a part that
        leaves the hand there falls the rest of the way flat into it. Its raised end may stand
        above the rim while it is tilted: the 385 mm container lid let go at θ = 0.5° (finger #2
        off its tip before the release opened the hand; on a busy machine, 3 of 4 trials
        through ``sdi run``) has its far end 3.2 mm up, its top 15.2 mm above the floor of a
        10 mm pocket, and then lay in the pocket -- it was judged a slip (dropped) because the
        whole-box test ``_in_pocket`` was applied to the tilted part."""
        if not self._lies_within(t_base_part, PLACED_TILT_RAD):
            return False
        corners = self._corners_in_hole(t_base_part)
        if not self._inside(corners[[0, 2, 4, 6]]):  # z = 0 on the part: its lower end
            return False
        floor, width, _ = self.scene.hole_dims_m
        c, tol = corners, INSERTED_TOL_M
        return bool(
            (c[:, 0] >= -tol).all()
            and (c[:, 0] <= floor + tol).all()
            and (np.abs(c[:, 1]) <= width / 2 + tol).all()
            and (c[:, 2] >= -tol).all()
        )

    def _tucking(self, t_base_part: Array) -> bool:
        """In the tuck (θ below the plan's ε2) with the part's lower end already in the pocket:
        a part that leaves the hand there drops the rest of the way into the pocket, which is
        where the tuck takes it. Measured: the dry cell, its spring pushed, clears the far
        wall and falls off finger #1 at θ ≈ 19° (< ε2 = 30°) whenever mu_b is 0.85x nominal
        (2 of 4 trials), and lies in its receptacle. A part lost in the regrasp (at θ0 > ε2)
        is still a slip."""
        eps2 = np.radians(self.scene.scenario.plan.eps2_deg)
        if eps2 <= PLACED_TILT_RAD:
            return False
        lower_end = self._corners_in_hole(t_base_part)[[0, 2, 4, 6]]  # z = 0 on the part
        return self._inside(lower_end) and self._lies_within(t_base_part, eps2)

    def _corners_in_hole(self, t_base_part: Array) -> Array:
        t, w, length = self.scene.part_dims_m
        xs = np.array(
            [[sx * t / 2, sy * w / 2, z] for sx in (-1, 1) for sy in (-1, 1) for z in (0, length)]
        )
        local = invert(self.scene.t_base_hole) @ t_base_part
        return xs @ local[:3, :3].T + local[:3, 3]

    def _inside(self, corners_in_hole: Array) -> bool:
        """Every corner between the pocket's walls, on or above its floor, below its rim."""
        floor, width, depth = self.scene.hole_dims_m
        # A part thicker than the hole is deep (the 14 mm dry cell in its 10 mm receptacle)
        # lies in it when it lies on the floor between the walls; it stands proud of the rim.
        top = max(depth, self.scene.part_dims_m[0])
        c, tol = corners_in_hole, INSERTED_TOL_M
        return bool(
            (c[:, 0] >= -tol).all()
            and (c[:, 0] <= floor + tol).all()
            and (np.abs(c[:, 1]) <= width / 2 + tol).all()
            and (c[:, 2] >= -tol).all()
            and (c[:, 2] <= top + tol).all()
        )

    def _lies_within(self, t_base_part: Array, tilt: float) -> bool:
        """The part's long axis within ``tilt`` of the pocket's floor."""
        axis_out = float(self.scene.t_base_hole[:3, 2] @ t_base_part[:3, 2])
        return abs(axis_out) < np.sin(tilt)

    def _in_pocket(self, t_base_part: Array, tilt: float = INSERTED_TILT_RAD) -> bool:
        corners = self._corners_in_hole(t_base_part)
        return self._inside(corners) and self._lies_within(t_base_part, tilt)

    def _at_home(self, t_base_part: Array) -> bool:
        home = self.scene.t_base_part_home
        near = np.linalg.norm(t_base_part[:3, 3] - home[:3, 3]) < HOME_TOL_M
        upright = float(t_base_part[:3, 2] @ home[:3, 2]) > np.cos(HOME_TILT_RAD)
        return bool(near and upright)
