"""Force mode, teach mode and freedrive: the arm made compliant to the wrench at its tool.

One admittance law serves all three, on the axes of a task frame: each cycle, along a
compliant axis, the speed grows with the error between the wrench the program asks the robot
to apply and the one the tool feels, loses the damping's share, and is held under that axis's
speed limit; the TCP is displaced by it and the joints follow through the inverse kinematics.
The wrench is the world's, as the e-Series' built-in sensor measures it at the flange, or an
external sensor's from RTDE (``ft_rtde_input_enable``). The same law runs in the kinematic
world, where the contact is a spring, and in the MuJoCo one, where it is the physics.

The controller's own gains are not published; these are the fake's (a virtual mass per axis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sdi_hw.fakes.ur.kinematics import Kinematics
from sdi_hw.fakes.ur.urscript.errors import ScriptRuntimeError
from sdi_hw.geometry import pose_to_matrix

#: Virtual mass (kg) of a translational and inertia (kg·m²) of a rotational compliant axis.
MASS_KG = 20.0
INERTIA_KG_M2 = 1.0
#: ``force_mode_set_damping``'s value is the share of speed lost per 2 ms (a 500 Hz cycle).
DAMPING_PERIOD_S = 0.002
DEFAULT_DAMPING = 0.005
DEFAULT_GAIN_SCALING = 1.0
#: Teach / freedrive: no target wrench, heavy damping, the hand-guiding speed limits.
TEACH_DAMPING = 0.05
TEACH_LIMITS = (0.25, 0.25, 0.25, 0.5, 0.5, 0.5)
#: Against a stiffness seen, the share of the way to the wanted wrench one cycle may go, and
#: how much of the stiffness seen is still believed a cycle later.
APPROACH_SHARE = 0.25
STIFFNESS_FADE = 0.99
#: The force-mode types the fake runs: 2 (the task frame as given). 1 and 3 transform the
#: frame by the TCP's position or speed; they are refused.
SUPPORTED_TYPES = frozenset({2})


@dataclass
class Compliance:
    """The compliant state of one controller; inactive until a program turns it on."""

    #: ``"force"``, ``"teach"``, ``"freedrive"`` or None.
    mode: str | None = None
    frame: np.ndarray = field(default_factory=lambda: np.eye(4))
    selection: np.ndarray = field(default_factory=lambda: np.zeros(6, bool))
    wrench: np.ndarray = field(default_factory=lambda: np.zeros(6))
    limits: np.ndarray = field(default_factory=lambda: np.zeros(6))
    damping: float = DEFAULT_DAMPING
    gain_scaling: float = DEFAULT_GAIN_SCALING
    #: The compliant speed along the task frame's axes (m/s, rad/s).
    vel: np.ndarray = field(default_factory=lambda: np.zeros(6))
    #: The stiffness each axis has shown (N/m, N·m/rad: the wrench's change over the last
    #: step's), fading when nothing pushes back; the last step and wrench it comes from.
    stiffness: np.ndarray = field(default_factory=lambda: np.zeros(6))
    _last_step: np.ndarray = field(default_factory=lambda: np.zeros(6))
    _last_ext: np.ndarray | None = None

    @property
    def active(self) -> bool:
        return self.mode is not None

    def set_force_mode(
        self,
        frame: list[float],
        selection: list[float],
        wrench: list[float],
        kind: int,
        limits: list[float],
    ) -> None:
        """``force_mode(task_frame, selection_vector, wrench, type, limits)``."""
        if int(kind) not in SUPPORTED_TYPES:
            raise ScriptRuntimeError(f"force_mode: type {kind} is not supported (only 2)")
        sel = np.array([bool(s) for s in selection])
        lim = np.array(limits, float)
        if np.any(lim < 0):
            raise ScriptRuntimeError("force_mode: limits must be >= 0")
        new_frame = pose_to_matrix(np.array(frame, float))
        if self.mode != "force" or not np.allclose(new_frame, self.frame):
            self.vel = np.zeros(6)
            self.stiffness = np.zeros(6)
        self.mode = "force"
        self.frame, self.selection = new_frame, sel
        self.wrench, self.limits = np.array(wrench, float), lim

    def set_free(self, mode: str, axes: list[float], frame: list[float] | None = None) -> None:
        """Teach mode (every axis) or freedrive (``freeAxes`` in ``feature``)."""
        self.mode = mode
        self.frame = np.eye(4) if frame is None else pose_to_matrix(np.array(frame, float))
        self.selection = np.array([bool(a) for a in axes])
        self.wrench = np.zeros(6)
        self.limits = np.array(TEACH_LIMITS)
        self.vel = np.zeros(6)

    def end(self, mode: str | None = None) -> None:
        """End the compliant mode (``mode`` given: only if that one is on)."""
        if mode is None or self.mode == mode:
            self.mode = None
            self.vel = np.zeros(6)

    def set_damping(self, damping: float) -> None:
        if not 0.0 <= damping <= 1.0:
            raise ScriptRuntimeError(f"force_mode_set_damping: {damping} is outside [0, 1]")
        self.damping = float(damping)

    def set_gain_scaling(self, scaling: float) -> None:
        if not 0.0 <= scaling <= 2.0:
            raise ScriptRuntimeError(f"force_mode_set_gain_scaling: {scaling} is outside [0, 2]")
        self.gain_scaling = float(scaling)

    def step(
        self,
        q: np.ndarray,
        tcp: np.ndarray,
        tcp_offset: np.ndarray,
        tcp_force: np.ndarray,
        dt: float,
        kin: Kinematics,
    ) -> np.ndarray:
        """The joints after one cycle of compliance from ``q`` (TCP pose ``tcp``, 4×4), given
        the external wrench on the tool in the base frame. Raises ``IKError`` when the
        displaced TCP cannot be reached."""
        r = self.frame[:3, :3]
        # the wrench the tool feels, in the task frame; the robot wants ext = -wrench
        ext = np.concatenate([r.T @ tcp_force[:3], r.T @ tcp_force[3:]])
        err = self.wrench + ext
        if self.mode != "force":
            err = ext  # teach / freedrive: the hand's push alone
        damping = TEACH_DAMPING if self.mode != "force" else self.damping
        keep = (1.0 - damping) ** (dt / DAMPING_PERIOD_S)
        inv_mass = np.array([1 / MASS_KG] * 3 + [1 / INERTIA_KG_M2] * 3) * self.gain_scaling
        vel = self.vel * keep + err * inv_mass * dt
        vel = np.clip(vel, -self.limits, self.limits)
        vel[~self.selection] = 0.0
        vel = self._against_stiffness(vel, ext, err, dt)
        self.vel = vel
        self._last_step = vel * dt
        if not vel.any():
            return q
        dp = r @ vel[:3] * dt
        dw = r @ vel[3:] * dt
        moved = tcp.copy()
        moved[:3, 3] += dp
        angle = math.sqrt(float(dw @ dw))
        if angle > 0:
            moved[:3, :3] = _rodrigues(dw / angle, angle) @ tcp[:3, :3]
        flange = moved @ np.linalg.inv(tcp_offset)
        return kin.inverse(flange, q)

    def _against_stiffness(
        self, vel: np.ndarray, ext: np.ndarray, err: np.ndarray, dt: float
    ) -> np.ndarray:
        """Against a stiff contact, step at most a quarter of the way to the wanted wrench a
        cycle (its stiffness as seen so far): a position step there is a large force step,
        and a full one would overshoot into a bounce (the wrench arrives a cycle or two late)."""
        last = self._last_ext
        self._last_ext = ext
        if last is None:
            return vel
        moved = np.abs(self._last_step) > 1e-9
        seen = np.zeros(6)
        seen[moved] = -(ext[moved] - last[moved]) / self._last_step[moved]
        self.stiffness = np.maximum(np.maximum(seen, 0.0), self.stiffness * STIFFNESS_FADE)
        stiff = self.stiffness > 0
        cap = np.full(6, np.inf)
        cap[stiff] = APPROACH_SHARE * np.abs(err[stiff]) / (self.stiffness[stiff] * dt)
        return np.clip(vel, -cap, cap)


def _rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    x, y, z = axis
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)
