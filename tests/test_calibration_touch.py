"""The touch-off and stroke fits of ``sdi calibrate tcp`` and ``gripper`` on synthetic data:
they recover what made the data, drop an outlier, and refuse data that cannot determine the
result (all touches alike, one tilt size, a count's reach unmeasured, too few or too close
counts); the gripper procedure's touches against a table double give the fingers' line from a
start that does not point quite straight down."""

from __future__ import annotations

import numpy as np
import pytest

from sdi_hw.calibration.errors import CalibrationRefused
from sdi_hw.calibration.gripper import (
    GripperOptions,
    fit_openings,
    measure_touches,
    opening_error_mm,
)
from sdi_hw.calibration.stroke_fit import fit_stroke
from sdi_hw.calibration.tcp import TCPOptions
from sdi_hw.calibration.touch import Tilt
from sdi_hw.calibration.touch_fit import Touch, fit_touches
from sdi_hw.config.robotiq import GRIPPER_MODELS
from sdi_hw.drivers.robotiq.gripper import MoveResult
from sdi_hw.drivers.robotiq.gripper_codec import (
    Activation,
    GripperStatus,
    ObjectStatus,
    StrokeMap,
)
from sdi_hw.geometry import rotation_about_axis

TCP = np.array([0.0014, -0.0009, 0.2131])
B = 0.011
SURFACE = -0.05
R0 = np.diag([1.0, -1.0, -1.0])  # tool pointing down


def _touch(tilt: Tilt, reach: float, tcp: np.ndarray = TCP, noise: float = 0.0) -> Touch:
    """Where the flange is when the fingertips' lowest corner is on the surface."""
    r = R0 @ tilt.rotation()
    low = abs(r[2, 0]) * reach + abs(r[2, 1]) * B
    # p_z + r[2] · t - low = surface
    p = np.array([0.45, -0.02, SURFACE + low - float(r[2] @ tcp) + noise])
    return Touch(r_base_flange=r, p_base_flange=p, group=tilt.group)


def test_the_tcp_fit_recovers_the_fingertips() -> None:
    rng = np.random.default_rng(1)
    touches = [_touch(t, 0.030, noise=rng.normal(0, 2e-6)) for t in TCPOptions().tilts()]
    fit = fit_touches(touches, B)
    assert np.allclose(fit.tcp_m, TCP, atol=3e-5)
    assert fit.surface_z_m == pytest.approx(SURFACE, abs=3e-5)
    assert fit.reach_x_m[None] == pytest.approx(0.030, abs=3e-5)
    assert not fit.dropped and max(abs(v) for v in fit.residuals_mm) < 0.01


def test_an_outlier_touch_is_dropped() -> None:
    tilts = [*TCPOptions().tilts(), Tilt("x", 30.0), Tilt("y", 20.0), Tilt("y", -20.0)]
    touches = [_touch(t, 0.030) for t in tilts]
    touches[1] = _touch(tilts[1], 0.030, noise=0.0008)  # 0.8 mm off: something in the way
    fit = fit_touches(touches, B)
    assert list(fit.dropped) == [1]
    assert np.allclose(fit.tcp_m, TCP, atol=1e-5)


def test_all_touches_alike_are_refused() -> None:
    touches = [_touch(Tilt("x", 30.0), 0.03) for _ in range(8)]
    with pytest.raises(CalibrationRefused, match="both ways about the tool's x"):
        fit_touches(touches, B)


def test_one_tilt_size_about_x_is_refused() -> None:
    tilts = [Tilt("x", 30.0), Tilt("x", -30.0), Tilt("y", 30.0), Tilt("y", -30.0)] * 2
    with pytest.raises(CalibrationRefused, match="all of one size"):
        fit_touches([_touch(t, 0.03) for t in tilts], B)


def test_no_tilt_about_y_is_refused() -> None:
    tilts = [Tilt("x", d) for d in (50.0, 15.0, -15.0, -50.0)] * 2
    with pytest.raises(CalibrationRefused, match="tool's y axis"):
        fit_touches([_touch(t, 0.03) for t in tilts], B)


def test_the_gripper_fit_takes_tz_and_one_reach_per_count() -> None:
    reach = {10: 0.0505, 100: 0.034, 200: 0.0153}
    tilts = [Tilt("x", 30.0, 10), Tilt("x", -30.0, 10)] + [
        Tilt("y", d, c) for c in reach for d in (30.0, -30.0)
    ]
    touches = [_touch(t, reach[t.group]) for t in tilts if t.group is not None]
    fit = fit_touches(touches, B, known_tcp_z_m=float(TCP[2]))
    for c, a in reach.items():
        assert fit.reach_x_m[c] == pytest.approx(a, abs=1e-6)
    assert fit.tcp_m[2] == pytest.approx(TCP[2])


def test_the_stroke_line_and_its_refusals() -> None:
    counts = [3, 70, 140, 210]
    line = fit_stroke(counts, [86.0 - 0.38 * c for c in counts])
    assert line.open_mm == pytest.approx(86.0) and line.mm_per_count == pytest.approx(0.38)
    assert line.points(3, 230) == [(3, pytest.approx(84.86)), (230, pytest.approx(-1.4))]
    bad = fit_stroke([*counts, 180], [*(86.0 - 0.38 * c for c in counts), 86.0 - 0.38 * 180 + 1])
    assert list(bad.dropped) == [180] and bad.mm_per_count == pytest.approx(0.38)
    with pytest.raises(CalibrationRefused, match="at least 3"):
        fit_stroke([3, 200, 200], [85.0, 10.0, 10.0])
    with pytest.raises(CalibrationRefused, match="span"):
        fit_stroke([100, 120, 140], [48.0, 40.0, 33.0])
    with pytest.raises(CalibrationRefused, match="grow"):
        fit_stroke([3, 100, 200], [10.0, 40.0, 80.0])


def test_touches_at_a_count_not_tilted_about_y_are_refused() -> None:
    """The fit never takes a reach as nothing: touches tilted about x whose fingers' reach no
    touch tilted about y measures are refused (fitted with a = 0 they moved the table's
    height, and so every reach, with no residual to show it)."""
    tilts = [Tilt("x", 30.0), Tilt("x", -30.0)] + [
        Tilt("y", d, c) for c in (10, 100, 200) for d in (30.0, -30.0)
    ]
    touches = [_touch(t, 0.03) for t in tilts]
    with pytest.raises(CalibrationRefused, match="y axis"):
        fit_touches(touches, B, known_tcp_z_m=float(TCP[2]))


#: The 2F of the procedure's test: its true line (opening at count 0, mm per count) and pads.
LINE = (86.55, 0.3695)
PAD = 0.008


class _Fingers:
    """A 2F whose fingers follow ``LINE``; commanded through the model's nominal map."""

    def __init__(self) -> None:
        self.stroke = StrokeMap.for_model(GRIPPER_MODELS["2F-85"])
        self.count = 3

    def opening_mm(self) -> float:
        return LINE[0] - LINE[1] * self.count

    async def move(self, width_mm: float, speed_mm_s: float, force_n: float) -> MoveResult:
        self.count = self.stroke.to_count(width_mm)
        c = self.count
        status = GripperStatus(1, 1, Activation.COMPLETE, ObjectStatus.AT_POSITION, 0, 0, c, c, 0)
        return MoveResult("reached", c, self.stroke.to_mm(c), 0.0, status)


class _Table:
    """The touch-offs of a tool whose start points ``r0`` (not quite down): each touch puts
    the lowest corner of the pads' bottom faces (at the TCP's height, ``B`` to each side,
    out to half the opening plus a pad) on the table."""

    def __init__(self, r0: np.ndarray, fingers: _Fingers) -> None:
        self.r0, self.fingers = r0, fingers

    async def find_surface(self) -> float:
        return SURFACE

    async def up_to_top(self) -> None:
        return None

    async def back_to_start(self) -> None:
        return None

    async def touch(self, tilt: Tilt, reach_x_m: float, half_width_m: float) -> Touch:
        r = self.r0 @ tilt.rotation()
        out = self.fingers.opening_mm() / 2000 + PAD
        corners = [TCP + np.array([sx * out, sy * B, 0.0]) for sx in (-1, 1) for sy in (-1, 1)]
        p = np.array([0.6, -0.1, SURFACE - min(float(r[2] @ c) for c in corners)])
        return Touch(r_base_flange=r, p_base_flange=p, group=tilt.group)


@pytest.mark.parametrize("tip_deg", [(0.0, 0.0), (0.8, 0.0), (-1.5, 0.7)])
async def test_the_gripper_procedure_measures_the_line_from_a_start_not_quite_down(
    tip_deg: tuple[float, float],
) -> None:
    """``sdi calibrate gripper``'s touches and fit, the tool's start turned by ``tip_deg``
    about its y and x axes (the camera's calibrations left it 0.8° off on issue 15's seed 1,
    and the line came out 3 mm short): the line is the fingers' own."""
    about_y, about_x = np.radians(tip_deg)
    r0 = (
        R0
        @ rotation_about_axis((0.0, 1.0, 0.0), about_y)
        @ rotation_about_axis((1.0, 0.0, 0.0), about_x)
    )
    fingers = _Fingers()
    opts = GripperOptions()
    x_tilts = [Tilt("x", opts.x_deg), Tilt("x", -opts.x_deg)]
    touches, _ = await measure_touches(
        _Table(r0, fingers),
        fingers,
        x_tilts,
        opts,
        B,
        PAD,
        lambda m: None,  # type: ignore[arg-type]
    )
    _, openings, line = fit_openings(touches, B, PAD, float(TCP[2]))
    assert len(openings) == len(opts.widths_mm)
    assert opening_error_mm(line, *LINE, 3, 230) < 0.01
