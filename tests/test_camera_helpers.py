"""Shared helpers for the camera tests (no tests here): a webcam fake aimed at a tag, waits."""

from __future__ import annotations

from sdi_hw.config.camera import CameraConfig, Intrinsics, TagLayout
from sdi_hw.fakes.webcam.fake import WebcamFake
from sdi_hw.fakes.webcam.render import RenderSettings
from sdi_hw.fakes.webcam.scene import aim_at_tag
from sdi_hw.fakes.world import KinematicWorld

#: A mildly distorting lens, used on both sides (the fake renders it, the driver models it).
LENS = Intrinsics(dist=(-0.08, 0.05, 0.0005, -0.0003, 0.0))
#: Generous: the other core may be busy with another test suite.
WAIT_S = 10.0


def camera_config(url: str, **kw: object) -> CameraConfig:
    """The driver's config for a fake at ``url``: same lens; layouts matching the world."""
    world = KinematicWorld()
    p = world.p
    base = dict(
        source=url,
        intrinsics=LENS,
        part_tag=TagLayout(
            tag_id=p.part_tag_id,
            size_m=p.part_tag_size_m,
            # The world's part tag sits half a part length above the part's frame.
            body_in_tag=(0.0, 0.0, -p.part_length_m / 2, 0.0, 0.0, 0.0),
        ),
        hole_tag=TagLayout(tag_id=p.hole_tag_id, size_m=p.hole_tag_size_m),
        stall_timeout_s=1.0,
        open_timeout_s=2.0,
        reconnect_min_s=0.05,
        reconnect_max_s=0.2,
    )
    base.update(kw)
    return CameraConfig(**base)  # type: ignore[arg-type]


def start_fake(
    look_at: str | None = "hole",
    distance_m: float = 0.45,
    *,
    tilt_deg: float = 15.0,
    fps: float = 15.0,
    **fake_kw: object,
) -> WebcamFake:
    world = KinematicWorld()
    if look_at is not None:
        aim_at_tag(world, look_at, distance_m, tilt_deg=tilt_deg, azimuth_deg=30, roll_deg=10)
    settings = RenderSettings.from_intrinsics(LENS)
    return WebcamFake(world, settings, fps=fps, **fake_kw).start()  # type: ignore[arg-type]
