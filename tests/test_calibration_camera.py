"""The camera and hand-eye calibrations' pieces without a cell: the webcam fake's board seen
where it lies, the intrinsics and AX = XB fits on frames the fake renders (views planned as
the survey plans them), their refusals on degenerate data, the plan's bounds, the options'
and the board spec's checks, the cell file written."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sdi_hw.calibration import camera, hand_eye
from sdi_hw.calibration.board_detect import BoardFinder, BoardView, board_pose
from sdi_hw.calibration.camera_fit import fit_intrinsics
from sdi_hw.calibration.cell_file import updated_text
from sdi_hw.calibration.errors import CalibrationRefused
from sdi_hw.calibration.hand_eye_fit import fit_hand_eye
from sdi_hw.calibration.views import (
    Bounds,
    ViewOptions,
    camera_pose,
    orbit_frame,
    plan_bounds,
    plan_views,
)
from sdi_hw.charuco import opencv_in_sheet
from sdi_hw.config.camera import CharucoBoardSpec, Intrinsics
from sdi_hw.config.cell import load_cell_config
from sdi_hw.errors import ConfigError
from sdi_hw.fakes.webcam.render import RenderSettings, TagRenderer
from sdi_hw.fakes.world.base import PrintedBoard
from sdi_hw.fakes.world.kinematic import KinematicWorld
from sdi_hw.fakes.world.scene import CellLayout
from sdi_hw.fakes.world.scene import board_pose as sheet_pose
from sdi_hw.geometry import camera_facing, invert, matrix_to_pose, se3

SPEC = CharucoBoardSpec()
SHEET = sheet_pose(CellLayout())
#: A camera a perturbed cell might have (f off by ~2 %, the principal point by ~5 px), at
#: half the simulated cell's 1080p to keep the renders quick (the cell's own size:
#: ``test_calibration_camera_sim.py``); the nominal one it is planned with.
SIZE = (960, 540)
TRUE = Intrinsics(
    width=960,
    height=540,
    fx=712.0,
    fy=686.0,
    cx=476.0,
    cy=275.0,
    dist=(0.03, -0.012, 6e-4, -4e-4, 0.0),
)
NOMINAL = Intrinsics(width=960, height=540, fx=700.0, fy=700.0, cx=480.0, cy=270.0)
X_TRUE = se3(Rotation.from_rotvec([0.03, -0.04, 0.02]).as_matrix(), (0.004, -0.083, 0.047))


def _views(cams: list[np.ndarray], intr: Intrinsics = TRUE) -> list[BoardView]:
    """The board's corners in the fake's frame from each camera pose (flange via X_TRUE)."""
    renderer = TagRenderer(RenderSettings.from_intrinsics(intr))
    finder = BoardFinder(SPEC)
    out = []
    for k, cam in enumerate(cams):
        img, _ = renderer.render(cam, [], boards=[PrintedBoard("board", SPEC, SHEET)])
        ids, px = finder.find(img)
        if finder.usable(ids, px):
            out.append(BoardView(finder.object_points(ids), px, ids, cam @ invert(X_TRUE), k))
    return out


def _planned(opts: ViewOptions) -> list[np.ndarray]:
    return [camera_pose(v, SHEET, NOMINAL) for v in plan_views(opts)]


@pytest.fixture(scope="module")
def camera_views() -> list[BoardView]:
    """17 views as ``sdi calibrate camera`` plans them."""
    return _views(_planned(dataclasses.replace(camera.DEFAULT_OPTIONS, views=17)))


@pytest.fixture(scope="module")
def hand_eye_views() -> list[BoardView]:
    """10 views as ``sdi calibrate hand-eye`` plans them."""
    return _views(_planned(dataclasses.replace(hand_eye.DEFAULT_OPTIONS, views=10)))


def test_the_fakes_board_is_seen_where_it_lies() -> None:
    cam = camera_facing(SHEET, 0.45, tilt_deg=30, azimuth_deg=40, roll_deg=10)
    (view,) = _views([cam])
    assert view.corners == (SPEC.squares_x - 1) * (SPEC.squares_y - 1)
    t = board_pose(view.obj, view.img, TRUE)
    want = invert(cam) @ SHEET @ opencv_in_sheet(SPEC)
    assert np.linalg.norm(t[:3, 3] - want[:3, 3]) < 5e-4
    assert np.degrees(Rotation.from_matrix(t[:3, :3].T @ want[:3, :3]).magnitude()) < 0.1
    assert KinematicWorld().boards()[0].spec == SPEC


def test_intrinsics_from_the_planned_views_meet_the_figures(
    camera_views: list[BoardView],
) -> None:
    fit = fit_intrinsics(camera_views[:15], SIZE, NOMINAL)
    k = fit.intrinsics
    assert abs(k.fx / TRUE.fx - 1) <= 0.005 and abs(k.fy / TRUE.fy - 1) <= 0.005
    assert abs(k.cx - TRUE.cx) <= 2.0 and abs(k.cy - TRUE.cy) <= 2.0
    assert fit.rms_px < 0.2 and not fit.dropped
    assert set(fit.to_json()["camera"]) == {"fx", "fy", "cx", "cy", "dist"}


def test_intrinsics_refused_when_every_view_is_alike() -> None:
    views = _views([camera_facing(SHEET, 0.4)] * 15)
    with pytest.raises(CalibrationRefused, match="orientations in the camera frame span"):
        fit_intrinsics(views, SIZE, NOMINAL)


def test_intrinsics_refused_with_too_few_views(camera_views: list[BoardView]) -> None:
    with pytest.raises(CalibrationRefused, match="at least 15"):
        fit_intrinsics(camera_views[:14], SIZE, NOMINAL)


def test_an_outlier_view_is_dropped(camera_views: list[BoardView]) -> None:
    views = list(camera_views)
    bad = views[5]
    noisy = bad.img + np.random.default_rng(1).normal(0, 3.0, bad.img.shape).astype(np.float32)
    views[5] = dataclasses.replace(bad, img=noisy)
    fit = fit_intrinsics(views, SIZE, NOMINAL)
    assert list(fit.dropped) == [bad.pose]
    assert abs(fit.intrinsics.fx / TRUE.fx - 1) <= 0.005


def test_hand_eye_from_the_planned_views_meets_the_figures(
    hand_eye_views: list[BoardView],
) -> None:
    fit = fit_hand_eye(hand_eye_views, TRUE)
    e = invert(X_TRUE) @ fit.t_flange_cam
    assert np.linalg.norm(e[:3, 3]) <= 0.001
    assert np.degrees(Rotation.from_matrix(e[:3, :3]).magnitude()) <= 0.2
    assert set(fit.methods) == {"tsai", "park", "horaud", "andreff", "daniilidis"}
    assert fit.method.endswith("refined") and len(fit.to_json()["cam_in_flange"]) == 6


def test_hand_eye_refused_when_the_flange_turns_about_one_axis_only() -> None:
    cams = [camera_facing(SHEET, 0.4, roll_deg=r) for r in np.linspace(-40, 40, 10)]
    with pytest.raises(CalibrationRefused, match="axes spread"):
        fit_hand_eye(_views(cams), TRUE)


def test_hand_eye_refused_with_too_few_views(hand_eye_views: list[BoardView]) -> None:
    with pytest.raises(CalibrationRefused, match="at least 10"):
        fit_hand_eye(hand_eye_views[:9], TRUE)


def test_the_plan_keeps_its_stated_bounds_and_refuses_beyond_the_limits() -> None:
    tcp = se3(None, (0.0, 0.0, 0.2))
    start_cam = camera_facing(SHEET, 0.41)
    start = [float(v) for v in matrix_to_pose(start_cam @ invert(X_TRUE) @ tcp)]
    orbit = orbit_frame(SHEET, start_cam)
    targets = [
        [float(v) for v in matrix_to_pose(camera_pose(v, orbit, TRUE) @ invert(X_TRUE) @ tcp)]
        for v in plan_views(camera.DEFAULT_OPTIONS)
    ]
    bounds = plan_bounds(start, targets, SHEET)
    assert all(bounds.holds(start, p, SHEET) is None for p in targets)
    assert bounds.turn_deg <= 60 and bounds.reach_m <= 0.4
    tight = Bounds(reach_m=0.05, turn_deg=bounds.turn_deg, clearance_m=0.08)
    assert "from the start" in (tight.holds(start, targets[3], SHEET) or "")
    low = [*targets[0][:2], float(SHEET[2, 3]) + 0.02, *targets[0][3:]]
    with pytest.raises(CalibrationRefused, match="fingertips"):
        plan_bounds(start, [low], SHEET)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"views": 14}, "at least 15"),
        ({"near_m": 0.1}, "near"),
        ({"tilt_deg": 70.0}, "tilt"),
        ({"frames": 0}, "frames"),
    ],
)
def test_view_options_are_checked(change: dict[str, float], match: str) -> None:
    with pytest.raises(CalibrationRefused, match=match):
        dataclasses.replace(camera.DEFAULT_OPTIONS, **change).check(15)


def test_a_board_whose_marker_does_not_fit_its_square_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "cell.toml"
    path.write_text("[camera]\nboard = { square_m = 0.02, marker_m = 0.03 }\n")
    with pytest.raises(ConfigError, match="marker_m"):
        load_cell_config(path)


def test_the_intrinsics_written_load_back(tmp_path: Path) -> None:
    text = "# my cell\n[camera]\nsource = 'x'  # the hand camera\n"
    k = TRUE
    value = {"width": k.width, "height": k.height, "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy}
    new = updated_text(text, {("camera", "intrinsics"): {**value, "dist": list(k.dist)}})
    assert new.startswith("# my cell") and "# the hand camera" in new
    path = tmp_path / "cell.toml"
    path.write_text(new)
    assert load_cell_config(path).camera.intrinsics == k
