"""``sdi probe camera SOURCE`` against the webcam fake: one JSON object and an annotated PNG."""

from __future__ import annotations

import json

import cv2
import numpy as np
from test_camera_helpers import start_fake

from sdi_hw.cli.main import main


def test_probe_prints_json_and_writes_png(tmp_path, capsys) -> None:
    fake = start_fake("hole", 0.4, tilt_deg=0)
    png = tmp_path / "probe.png"
    try:
        rc = main(["probe", "camera", fake.url, "--frames", "8", "--json", "--png", str(png)])
    finally:
        fake.stop()
    assert rc == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1
    report = json.loads(out[0])
    assert report["resolution"] == [1920, 1080] and report["backend"] == "FFMPEG"
    assert 3.0 < report["fps_measured"] < 60.0
    (det,) = report["detections"]
    assert det["id"] == 2 and det["size_m"] == 0.03
    # The probe's default config has no distortion while the fake's lens has a little: the
    # pose is close, not exact (tilt 0 at 0.4 m puts the tag on the optical axis).
    assert abs(det["cam_pose"][2] - 0.4) < 0.005
    assert np.allclose(det["center"], (960, 540), atol=3)
    img = cv2.imread(str(png))
    assert img.shape == (1080, 1920, 3)


def test_probe_human_output_and_bad_source(tmp_path, capsys) -> None:
    fake = start_fake("hole", 0.4)
    try:
        assert (
            main(["probe", "camera", fake.url, "--frames", "3", "--png", str(tmp_path / "p.png")])
            == 0
        )
    finally:
        fake.stop()
    assert "1920×1080" in capsys.readouterr().out
    assert main(["probe", "camera", "ftp://nowhere"]) == 1
    assert "expected /dev/videoN" in capsys.readouterr().err
