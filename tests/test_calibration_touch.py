"""The touch-off and stroke fits of ``sdi calibrate tcp`` and ``gripper`` on synthetic data:
they recover what made the data, drop an outlier, and refuse data that cannot determine the
result (all touches alike, one tilt size, too few or too close counts)."""

from __future__ import annotations

import numpy as np
import pytest

from sdi_hw.calibration.errors import CalibrationRefused
from sdi_hw.calibration.stroke_fit import fit_stroke
from sdi_hw.calibration.tcp import TCPOptions
from sdi_hw.calibration.touch import Tilt
from sdi_hw.calibration.touch_fit import Touch, fit_touches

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
    tilts = [Tilt("x", 30.0), Tilt("x", -30.0)] + [
        Tilt("y", d, c) for c in reach for d in (30.0, -30.0)
    ]
    touches = [_touch(t, reach.get(t.group, 0.02) if t.group else 0.02) for t in tilts]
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
