"""The webcam fake on the wire: multipart MJPEG framing, snapshot, 404, fault hooks, and
``sdi fake webcam`` started alone (JSON URL, clean stop on SIGTERM)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import urllib.error
import urllib.request

import cv2
import numpy as np
import pytest
from test_camera_helpers import WAIT_S, start_fake

from sdi_hw.fakes.webcam.fake import WebcamFake, draw_stamp, read_stamp
from sdi_hw.fakes.webcam.mjpeg import BOUNDARY


def _read_until(sock: socket.socket, marker: bytes, buf: bytes) -> bytes:
    while marker not in buf:
        chunk = sock.recv(65536)
        if not chunk:
            raise ConnectionError("closed")
        buf += chunk
    return buf


def _read_part(sock: socket.socket, buf: bytes) -> tuple[dict[str, str], bytes, bytes]:
    """One multipart part: its headers, its JPEG, and what is left in the buffer."""
    buf = _read_until(sock, b"\r\n\r\n", buf)
    head, rest = buf.split(b"\r\n\r\n", 1)
    lines = head.decode().split("\r\n")
    assert lines[0] == f"--{BOUNDARY}"
    headers = dict(line.split(": ", 1) for line in lines[1:])
    n = int(headers["Content-Length"])
    while len(rest) < n + 2:
        rest += sock.recv(65536)
    assert rest[n : n + 2] == b"\r\n"
    return headers, rest[:n], rest[n + 2 :]


def test_stream_is_multipart_jpeg_with_a_boundary() -> None:
    fake = start_fake(stamp_frames=True)
    try:
        port = fake.server.port
        with socket.create_connection(("127.0.0.1", port), timeout=WAIT_S) as sock:
            sock.sendall(b"GET /stream.mjpg HTTP/1.1\r\nHost: x\r\n\r\n")
            buf = _read_until(sock, b"\r\n\r\n", b"")
            head, buf = buf.split(b"\r\n\r\n", 1)
            assert head.startswith(b"HTTP/1.0 200")
            assert f"multipart/x-mixed-replace; boundary={BOUNDARY}".encode() in head
            seqs = []
            for _ in range(3):
                headers, jpeg, buf = _read_part(sock, buf)
                assert headers["Content-Type"] == "image/jpeg"
                img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
                assert img.shape == (1080, 1920)
                seqs.append(read_stamp(img))
            assert seqs == sorted(set(seqs))  # each part a new frame, in order
    finally:
        fake.stop()


def test_snapshot_and_unknown_paths() -> None:
    fake = start_fake()
    base = f"http://127.0.0.1:{fake.server.port}"
    try:
        with urllib.request.urlopen(f"{base}/snapshot.jpg", timeout=WAIT_S) as r:
            assert r.headers["Content-Type"] == "image/jpeg"
            img = cv2.imdecode(np.frombuffer(r.read(), np.uint8), cv2.IMREAD_GRAYSCALE)
            assert img.shape == (1080, 1920)
        with pytest.raises(urllib.error.HTTPError) as info:
            urllib.request.urlopen(f"{base}/nope", timeout=WAIT_S)
        assert info.value.code == 404
        fake.faults.stall(True)
        with pytest.raises(urllib.error.HTTPError) as info:
            urllib.request.urlopen(f"{base}/snapshot.jpg", timeout=WAIT_S)
        assert info.value.code == 503
    finally:
        fake.stop()


def test_drop_closes_open_streams() -> None:
    fake = start_fake()
    try:
        with socket.create_connection(("127.0.0.1", fake.server.port), timeout=WAIT_S) as sock:
            sock.sendall(b"GET /stream.mjpg HTTP/1.0\r\n\r\n")
            _read_until(sock, b"Content-Length", b"")
            fake.faults.drop_clients()
            while sock.recv(65536):  # drains, then the server closes: recv returns b""
                pass
    finally:
        fake.stop()


def test_truth_is_kept_per_frame_and_faults_change_the_picture() -> None:
    fake = start_fake("hole", 0.4)
    try:
        with urllib.request.urlopen(fake.url, timeout=WAIT_S):  # somebody watches: it renders
            assert fake.board.wait_newer(0, WAIT_S) is not None
        seq, _, truth = fake.truth()
        assert set(truth) == {2} and fake.truth(seq)[0] == seq
        img, _ = fake.render_once()
        assert (img < 60).sum() > 1000  # the black of a tag is in the picture
        fake.faults.black(True)
        img, truth = fake.render_once()
        assert img.max() == 0 and truth == {}
        fake.faults.clear()
        assert not fake.faults.is_black
    finally:
        fake.stop()


def test_stamp_round_trips() -> None:
    img = np.full((64, 512), 128, np.uint8)
    draw_stamp(img, 0xA5F03)
    assert read_stamp(img) == 0xA5F03


def test_bad_frame_rate_is_refused() -> None:
    with pytest.raises(ValueError, match="fps"):
        WebcamFake(fps=0)


def test_cli_prints_the_url_and_stops_on_sigterm() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "sdi_hw.cli.main", "fake", "webcam", "--json", "--fps", "5"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        line = proc.stdout.readline()  # blocks until the fake prints (or dies: b"")
        url = json.loads(line)["url"]
        assert url.startswith("http://127.0.0.1:") and url.endswith("/stream.mjpg")
        cap = cv2.VideoCapture(url, cv2.CAP_FFMPEG)
        ok, frame = cap.read()
        cap.release()
        assert ok and frame.shape == (1080, 1920, 3)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=WAIT_S) == 0
        assert "stopped" in proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_faults_can_be_set_over_http() -> None:
    fake = start_fake()
    base = f"http://127.0.0.1:{fake.server.port}/faults"

    def get(query: str) -> dict:
        with urllib.request.urlopen(f"{base}?{query}", timeout=WAIT_S) as r:
            return json.loads(r.read())

    try:
        state = get("stall=1&wrong_id=2:5&occlude=1")
        assert state["stall"] is True and state["wrong_ids"] == {"2": 5}
        assert state["occluded"] == [1] and fake.faults.stalled
        assert fake.faults.shown_id(2) == 5
        assert get("wrong_id=2:&unocclude=1&black=on")["wrong_ids"] == {}
        assert get("drop=1")["drops"] == 1
        assert get("clear=1") == {**get(""), "stall": False, "black": False}
        for bad in ("stall=maybe", "occlude=x", "colour=red"):
            with pytest.raises(urllib.error.HTTPError) as info:
                urllib.request.urlopen(f"{base}?{bad}", timeout=WAIT_S)
            assert info.value.code == 400
    finally:
        fake.stop()
