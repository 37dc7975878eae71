"""``sdi calibrate hand-eye``: the camera's optical frame in the flange frame.

The survey (``views.py``) moves the camera through ``views`` poses around the board lying
still in the cell, turning the flange about different axes; ``hand_eye_fit.fit_hand_eye``
solves AX = XB from the flange poses and the board poses seen, with the file's intrinsics
(calibrate the camera first), comparing ``cv2.calibrateHandEye``'s methods and keeping the
best. The motion and its bounds are stated first and nothing moves without a yes.

What it writes (``file_updates``): ``[camera] cam_in_flange`` ([x, y, z, rx, ry, rz], m and
rad: the camera's optical frame, OpenCV's, in the flange frame) and its id in
``[calibration]``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from sdi_hw.calibration import motion
from sdi_hw.calibration.hand_eye_fit import MIN_VIEWS, HandEyeFit, fit_hand_eye
from sdi_hw.calibration.views import Say, ViewOptions, survey
from sdi_hw.calibration.vision_plot import draw_hand_eye_residuals
from sdi_hw.calibration.vision_result import VisionCalibration, record_run
from sdi_hw.config.cell import CellConfig
from sdi_hw.geometry import angle_between_rotations, pose_to_matrix

#: Default views: 12 (the issue: at least 10), tilted and rolled to turn the flange about
#: every axis, the board kept near the image centre (the pose from its corners is best there).
DEFAULT_OPTIONS = ViewOptions(views=12, tilt_deg=35.0, roll_deg=30.0, shift=0.0)
#: The figures a ``--check`` holds the file's values to (issue 15).
CHECK_MM = 1.0
CHECK_DEG = 0.2


class HandEyeCalibration(VisionCalibration[HandEyeFit]):
    """One run (``VisionCalibration``) and what it writes and checks."""

    def file_updates(self) -> dict[tuple[str, ...], Any]:
        """The cell file's keys this calibration sets (``cell_file.update_cell_file``)."""
        return {
            ("camera", "cam_in_flange"): self.fit.cam_in_flange,
            ("calibration", "hand_eye"): self.cal_id,
        }

    def check_against(self, cfg: CellConfig) -> dict[str, Any]:
        """The measurement against the file's ``cam_in_flange``, held to the figures."""
        f = pose_to_matrix(cfg.camera.cam_in_flange)
        x = self.fit.t_flange_cam
        out: dict[str, Any] = {
            "position_mm": 1000 * float(np.linalg.norm(f[:3, 3] - x[:3, 3])),
            "rotation_deg": float(np.degrees(angle_between_rotations(f[:3, :3], x[:3, :3]))),
        }
        out["ok"] = bool(out["position_mm"] <= CHECK_MM and out["rotation_deg"] <= CHECK_DEG)
        return out

    def written(self) -> str:
        return "the camera's mount (cam_in_flange)"


async def calibrate_hand_eye(
    cfg: CellConfig, opts: ViewOptions, confirm: motion.Confirm, out_dir: str | Path, say: Say
) -> HandEyeCalibration:
    """The whole procedure on ``cfg``'s arm and camera (the module's docstring)."""
    opts.check(MIN_VIEWS)
    sv = await survey("hand-eye", cfg, opts, confirm, say)
    fit = fit_hand_eye(sv.views, cfg.camera.intrinsics)
    cal_id, record, png = record_run(
        "hand-eye", fit, sv, opts, out_dir, lambda p, t: draw_hand_eye_residuals(fit, p, t)
    )
    say(
        f"cam_in_flange {[round(v, 5) for v in fit.cam_in_flange]} ({fit.method}); "
        f"RMS {fit.rms_px:.3f} px over {len(fit.used)} views; record {record}"
    )
    return HandEyeCalibration(cal_id, fit, sv, record, png)
