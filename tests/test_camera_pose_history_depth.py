"""The flange-pose history reaches back far enough for a frame located late on a busy host."""

from __future__ import annotations

import numpy as np

from sdi_hw.drivers.camera.pose_history import PoseHistory

RTDE_HZ = 500.0


def test_default_history_matches_a_frame_captured_3_s_ago_at_500_hz() -> None:
    h = PoseHistory()
    n = int(4.0 * RTDE_HZ)  # 4 s of an e-Series stream, the arm still at its view pose
    for i in range(n):
        h.add(i / RTDE_HZ, [0.4, 0.1, 0.3 + i * 1e-6, 0.0, 3.14, 0.0])
    now = (n - 1) / RTDE_HZ
    t = h.at(now - 3.1)  # the oldest frame seen located under load (two cells at once)
    assert np.isclose(t[2, 3], 0.3 + (now - 3.1) * RTDE_HZ * 1e-6)
