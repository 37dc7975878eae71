"""``sdi calibrate camera``: the camera's intrinsics and distortion from the ChArUco board.

The survey (``views.py``) moves the camera through ``views`` poses around the board lying in
the cell (the board's print from ``[camera.board]``; where it lies is found, not
configured); ``camera_fit.fit_intrinsics`` fits the intrinsics to the corners seen, with its
data checks. The motion and its bounds are stated first and nothing moves without a yes.

What it writes (``file_updates``): ``[camera] intrinsics`` (image size, fx, fy, cx, cy,
dist) and its id in ``[calibration]``. Calibrate the camera before the hand-eye: that one
reads the intrinsics from the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sdi_hw.calibration import motion
from sdi_hw.calibration.camera_fit import MIN_VIEWS, CameraFit, fit_intrinsics
from sdi_hw.calibration.views import Say, ViewOptions, survey
from sdi_hw.calibration.vision_plot import draw_camera_residuals
from sdi_hw.calibration.vision_result import VisionCalibration, record_run
from sdi_hw.config.cell import CellConfig

#: Default views: 18 (the issue: at least 15), spread in tilt, distance and image position.
DEFAULT_OPTIONS = ViewOptions(views=18, tilt_deg=35.0, roll_deg=25.0, shift=0.3)
#: The figures a ``--check`` holds the file's values to (issue 15).
CHECK_FOCAL_REL = 0.005
CHECK_PRINCIPAL_PX = 2.0


class CameraCalibration(VisionCalibration[CameraFit]):
    """One run (``VisionCalibration``) and what it writes and checks."""

    def file_updates(self) -> dict[tuple[str, ...], Any]:
        """The cell file's keys this calibration sets (``cell_file.update_cell_file``)."""
        k = self.fit.intrinsics
        intrinsics = {
            "width": k.width,
            "height": k.height,
            "fx": k.fx,
            "fy": k.fy,
            "cx": k.cx,
            "cy": k.cy,
            "dist": list(k.dist),
        }
        return {("camera", "intrinsics"): intrinsics, ("calibration", "camera"): self.cal_id}

    def check_against(self, cfg: CellConfig) -> dict[str, Any]:
        """The measurement against the file's intrinsics, held to the figures."""
        got, f = self.fit.intrinsics, cfg.camera.intrinsics
        out: dict[str, Any] = {
            "focal_rel": max(abs(f.fx / got.fx - 1), abs(f.fy / got.fy - 1)),
            "principal_px": max(abs(f.cx - got.cx), abs(f.cy - got.cy)),
            "image_size_matches": (f.width, f.height) == (got.width, got.height),
        }
        out["ok"] = bool(
            out["focal_rel"] <= CHECK_FOCAL_REL
            and out["principal_px"] <= CHECK_PRINCIPAL_PX
            and out["image_size_matches"]
        )
        return out

    def written(self) -> str:
        return "the camera's intrinsics"


async def calibrate_camera(
    cfg: CellConfig, opts: ViewOptions, confirm: motion.Confirm, out_dir: str | Path, say: Say
) -> CameraCalibration:
    """The whole procedure on ``cfg``'s arm and camera (the module's docstring)."""
    opts.check(MIN_VIEWS)
    sv = await survey("camera", cfg, opts, confirm, say)
    fit = fit_intrinsics(sv.views, sv.image_size, cfg.camera.intrinsics)
    cal_id, record, png = record_run(
        "camera",
        fit,
        sv,
        opts,
        out_dir,
        lambda p, t: draw_camera_residuals(fit, sv.image_size, p, t),
    )
    k = fit.intrinsics
    say(
        f"fx {k.fx:.1f}, fy {k.fy:.1f}, cx {k.cx:.1f}, cy {k.cy:.1f} px, dist "
        f"{[round(d, 4) for d in k.dist]}; RMS {fit.rms_px:.3f} px over {len(fit.used)} views; "
        f"record {record}"
    )
    return CameraCalibration(cal_id, fit, sv, record, png)
