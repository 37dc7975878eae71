"""CPU cost of one 500 Hz cycle of the fake UR controller, per motion kind.

The controller is built without the network (no ``start()``: no clock, no servers) and its
cycle ``FakeURController._step`` is called back to back with the motion set directly, so the
figure is the tick's own cost (program step, motion, kinematics, world push, wrench, cycle
log, RTDE publish with no client). The world is the lego cell's ``MujocoWorld``, built but not
stepped (its thread is not started): pushing the flange pose and reading the wrench cost what
they cost in ``sdi sim``, the physics runs elsewhere. Motions: movel (a 0.2 m line with a
0.5 rad turn), movej, servoj (a target updated every cycle, as the driver's servo stream
does), speedl (a twist with a turn), idle. ``--trace FILE`` also saves every published q,
qd, TCP pose and TCP twist, so two builds can be compared value by value (``--compare FILE``).

Writes ``bench/results/ur_tick.json`` (``--label`` names the run: before / after).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from sdi_hw.fakes.ur.controller import FakeURController
from sdi_hw.fakes.ur.kinematics import for_model
from sdi_hw.fakes.ur.models import DEFAULT_MODEL
from sdi_hw.fakes.ur.motion import Idle, JointMove, LinearMove, Servo, SpeedL
from sdi_hw.fakes.world.mujoco_world import MujocoWorld

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "bench" / "results" / "ur_tick.json"


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


_WORLD: MujocoWorld | None = None


def _controller() -> FakeURController:
    """A controller on the lego world, the arm at the world's home pose."""
    global _WORLD
    if _WORLD is None:
        _WORLD = MujocoWorld("lego")
    home = _WORLD.scene.t_base_flange_home
    _WORLD.set_flange_pose(home)
    return FakeURController(_WORLD)


def _motion(kind: str, ctrl: FakeURController, n: int):
    """The motion and a per-cycle hook (servoj: a new target each cycle)."""
    t0 = ctrl.kinematics.forward(ctrl.q)
    if kind == "movel":
        t1 = t0.copy()
        t1[:3, 3] += [0.12, -0.1, -0.12]
        t1[:3, :3] = _rot([0.3, 1.0, 0.2], 0.5) @ t0[:3, :3]
        # long enough to cover the n cycles: duration = n·dt·1.2
        return LinearMove(
            t0, t1, ctrl.q, a=1.2, v=0.25, t=n * ctrl.dt * 1.2, kin=ctrl.kinematics
        ), None
    if kind == "movej":
        return JointMove(
            ctrl.q,
            ctrl.q + np.array([0.4, -0.3, 0.3, 0.2, -0.2, 0.5]),
            1.4,
            1.0,
            t=n * ctrl.dt * 1.2,
        ), None
    if kind == "servoj":
        m = Servo(ctrl.q.copy(), 0.008, qd_max=ctrl.kinematics.QD_MAX)
        q_start = ctrl.q.copy()

        def hook(i: int) -> None:
            s = i / n
            m.set_target(q_start + np.array([0.3, -0.2, 0.25, 0.1, -0.1, 0.3]) * s, 0.008)

        return m, hook
    if kind == "speedl":
        twist = np.array([0.02, -0.01, 0.015, 0.05, -0.03, 0.08])
        return SpeedL(t0, ctrl.tcp_matrix, np.zeros(6), twist, a=1.0, kin=ctrl.kinematics), None
    return Idle(), None


def run_kind(kind: str, n: int, repeats: int):
    best = math.inf
    trace = None
    for _ in range(repeats):
        ctrl = _controller()
        m, hook = _motion(kind, ctrl, n)
        ctrl.start_motion(m)
        rows = []
        total = 0.0
        for i in range(n):
            if hook is not None:
                hook(i)
            t = time.perf_counter()
            ctrl.cycle += 1
            ctrl.timestamp = ctrl.cycle * ctrl.dt
            ctrl._step()
            total += time.perf_counter() - t
            rows.append(np.concatenate([ctrl.q, ctrl.qd, ctrl.tcp_pose, ctrl.tcp_twist]))
        best = min(best, total / n)
        trace = np.array(rows)
    return best * 1e6, trace


def _rotvec_error(trace: np.ndarray) -> float:
    r_pub = Rotation.from_rotvec(trace[:, 15:18])
    kin = for_model(DEFAULT_MODEL)  # the controller's (``_controller`` takes the default)
    r_fk = Rotation.from_matrix(np.stack([kin.forward(q)[:3, :3] for q in trace[:, :6]]))
    return float((r_pub.inv() * r_fk).magnitude().max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cycles", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--label", default="after")
    ap.add_argument("--trace", type=Path, help="save the published values (npz)")
    ap.add_argument("--compare", type=Path, help="compare the published values with this npz")
    ap.add_argument("--out", type=Path, default=RESULT)
    args = ap.parse_args()
    kinds = ["movel", "movej", "servoj", "speedl", "idle"]
    per_tick: dict[str, float] = {}
    traces: dict[str, np.ndarray] = {}
    for k in kinds:
        per_tick[k], traces[k] = run_kind(k, args.cycles, args.repeats)
        print(f"{k:7s} {per_tick[k]:8.1f} us/tick")
    if args.trace:
        np.savez(args.trace, **traces)
    diffs = {}
    if args.compare:
        ref = np.load(args.compare)
        for k in kinds:
            a, b = ref[k], traces[k]
            # the rotation as an angle between the two (a rotation vector near π is not
            # a well-conditioned thing to compare component by component)
            rot = Rotation.from_rotvec(a[:, 15:18]).inv() * Rotation.from_rotvec(b[:, 15:18])
            diffs[k] = {
                "q_rad": float(np.abs(a[:, 0:6] - b[:, 0:6]).max()),
                "qd_rad_s": float(np.abs(a[:, 6:12] - b[:, 6:12]).max()),
                "tcp_position_m": float(np.abs(a[:, 12:15] - b[:, 12:15]).max()),
                "tcp_rotation_rad": float(rot.magnitude().max()),
                "tcp_twist": float(np.abs(a[:, 18:24] - b[:, 18:24]).max()),
                # each trace's published rotation against the flange rotation of its own q
                # (the bench's TCP is the flange): the rotation vector's own accuracy
                "ref_rotvec_error_rad": _rotvec_error(a),
                "this_rotvec_error_rad": _rotvec_error(b),
            }
            print(k, {n: f"{v:.2g}" for n, v in diffs[k].items()})
    doc = json.loads(args.out.read_text()) if args.out.exists() else {}
    doc[args.label] = {
        "us_per_tick_mean": {k: round(v, 1) for k, v in per_tick.items()},
        "cycles": args.cycles,
        "repeats_best_of": args.repeats,
        "max_abs_diff_vs_reference_trace": diffs or None,
        "python": platform.python_version(),
        "when_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    if "before" in doc and "after" in doc:
        b, a = doc["before"]["us_per_tick_mean"], doc["after"]["us_per_tick_mean"]
        doc["speedup"] = {k: round(b[k] / a[k], 2) for k in b if k in a and a[k] > 0}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
