"""``sdi fake webcam``: start the webcam fake alone and print its stream URL."""

from __future__ import annotations

import argparse
import signal
import threading

from sdi_hw.config.camera import CameraConfig
from sdi_hw.config.cell import load_cell_config
from sdi_hw.fakes.webcam.fake import DEFAULT_FPS, WebcamFake
from sdi_hw.fakes.webcam.render import RenderSettings
from sdi_hw.fakes.webcam.scene import aim_at_tag
from sdi_hw.fakes.world.kinematic import KinematicWorld
from sdi_hw.output import emit_json, progress

HELP = "serve rendered AprilTag frames of the cell as MJPEG over HTTP on 127.0.0.1"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--port", type=int, default=0, help="TCP port (0 = any free port)")
    parser.add_argument("--fps", type=float, default=DEFAULT_FPS, help="frame rate")
    parser.add_argument("--config", help="cell config TOML: the camera's intrinsics are used")
    parser.add_argument(
        "--look-at",
        choices=["part", "hole", "none"],
        default="hole",
        help="move the world's flange so the camera looks at this tag (none: leave the world)",
    )
    parser.add_argument("--distance", type=float, default=0.45, help="camera–tag distance (m)")
    parser.add_argument("--tilt", type=float, default=15.0, help="view angle off the normal (°)")
    parser.add_argument("--noise", type=float, default=1.0, help="sensor noise σ (grey levels)")
    parser.add_argument("--blur", type=float, default=0.6, help="optical blur σ (pixels)")
    parser.add_argument("--exposure", type=float, default=1.0, help="exposure gain")
    parser.add_argument("--json", action="store_true", help='print {"url": ...} as JSON')


def run(args: argparse.Namespace) -> int:
    cam_cfg = load_cell_config(args.config).camera if args.config else CameraConfig()
    settings = RenderSettings.from_intrinsics(
        cam_cfg.intrinsics,
        noise_sigma=args.noise,
        blur_sigma_px=args.blur,
        exposure_gain=args.exposure,
    )
    world = KinematicWorld()
    if args.look_at != "none":
        aim_at_tag(world, args.look_at, args.distance, tilt_deg=args.tilt)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    fake = WebcamFake(world, settings, fps=args.fps, port=args.port).start()
    try:
        if args.json:
            emit_json({"url": fake.url})
        else:
            print(fake.url, flush=True)
        progress(f"webcam fake: {settings.width}×{settings.height} at {args.fps} fps; Ctrl-C stops")
        stop.wait()
    finally:
        fake.stop()
        progress("webcam fake: stopped")
    return 0
