"""Locate the part and the hole: detect over N frames, average, and move into the base frame.

``T_base_body = T_base_flange(t_frame) · T_flange_cam · T_cam_tag · T_tag_body`` per frame,
with the flange pose taken at the frame's own timestamp (the arm may be moving), then a
robust average over the frames. A tag that is not seen often enough is a result with a
reason ("not seen", "black frames", "saw other ids"), not an exception.
"""

from __future__ import annotations

import asyncio
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import msgspec
import numpy as np
from scipy.spatial.transform import Rotation

from sdi_hw.config.camera import CameraConfig, TagLayout
from sdi_hw.drivers.camera.averaging import average_poses
from sdi_hw.drivers.camera.camera import Camera
from sdi_hw.drivers.camera.capture import Frame
from sdi_hw.drivers.camera.pose_history import Array, FlangePoseAt
from sdi_hw.drivers.camera.tags import TagDetector, TagPose, TagSighting, as_grey, estimate_tag_pose
from sdi_hw.geometry import matrix_to_pose, pose_to_matrix

#: Mean grey level below which a frame counts as black (lens cap, dead sensor, no light):
#: a dark but usable indoor frame sits well above 20 on an 8-bit scale.
BLACK_LEVEL = 8.0


@dataclass(frozen=True)
class FrameTags:
    """The tags found in one frame, with the frame's stamp and when detection finished."""

    seq: int
    stamp: float
    detected_at: float
    mean_level: float
    sightings: list[TagSighting] = field(repr=False)

    @property
    def latency_s(self) -> float:
        """From the frame's (arrival) stamp to its detection result."""
        return self.detected_at - self.stamp

    @property
    def black(self) -> bool:
        return self.mean_level < BLACK_LEVEL

    def find(self, tag_id: int) -> TagSighting | None:
        """The sighting of ``tag_id`` (the most confident if the id appears twice)."""
        hits = [s for s in self.sightings if s.tag_id == tag_id]
        return max(hits, key=lambda s: s.decision_margin) if hits else None


@dataclass(frozen=True)
class Located:
    """Where a tagged body is, or why it was not found."""

    name: str
    tag_id: int
    seen: bool
    reason: str
    frames: int
    sightings: int
    used: int
    t_cam_tag: Array | None = None
    t_base_tag: Array | None = None
    t_base_body: Array | None = None
    spread_mm: float = 0.0
    spread_deg: float = 0.0
    stamp: float = 0.0
    other_ids: tuple[int, ...] = ()
    #: How far the tag was turned to face along the layout's ``face_normal_in_base`` (°).
    normal_correction_deg: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary; poses as UR ``[x, y, z, rx, ry, rz]``."""

        def pose(t: Array | None) -> list[float] | None:
            return None if t is None else [round(float(v), 6) for v in matrix_to_pose(t)]

        return {
            "name": self.name,
            "tag_id": self.tag_id,
            "seen": self.seen,
            "reason": self.reason,
            "frames": self.frames,
            "sightings": self.sightings,
            "used": self.used,
            "cam_pose": pose(self.t_cam_tag),
            "base_tag_pose": pose(self.t_base_tag),
            "base_body_pose": pose(self.t_base_body),
            "spread_mm": round(self.spread_mm, 4),
            "spread_deg": round(self.spread_deg, 4),
            "other_ids": list(self.other_ids),
            "normal_correction_deg": round(self.normal_correction_deg, 4),
        }


def face_along(t_base_tag: Array, normal: tuple[float, float, float]) -> tuple[Array, float]:
    """Turn the tag about its centre, by the smallest rotation, so its z is ``normal``.

    Returns the corrected pose and the angle turned (°), which tells how far the estimate (or
    the hand-eye transform) was from the known plane.
    """
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    z = t_base_tag[:3, 2]
    axis = np.cross(z, n)
    s, c = float(np.linalg.norm(axis)), float(np.clip(z @ n, -1.0, 1.0))
    angle = float(np.arctan2(s, c))
    out = t_base_tag.copy()
    if s > 1e-12:
        out[:3, :3] = Rotation.from_rotvec(axis / s * angle).as_matrix() @ t_base_tag[:3, :3]
    return out, float(np.degrees(angle))


class TagLocator:
    """Detection in one worker thread, averaging and the base-frame transform on the loop."""

    def __init__(
        self,
        camera: Camera,
        cfg: CameraConfig | None = None,
        flange_pose_at: FlangePoseAt | None = None,
        *,
        fit_edges: bool = True,
    ) -> None:
        self.camera = camera
        self.cfg = cfg or camera.cfg
        self.flange_pose_at = flange_pose_at
        self._t_flange_cam = pose_to_matrix(self.cfg.cam_in_flange)
        # fit_edges=False: AprilTag's corners alone (see drivers/camera/tags.py).
        self._detector = TagDetector(self.cfg, fit_edges=fit_edges)
        # pyapriltags' detector is not re-entrant: one worker thread owns it.
        self._executor = ThreadPoolExecutor(1, thread_name_prefix="apriltag")
        self._last_seq = 0

    async def close(self) -> None:
        await asyncio.to_thread(self._executor.shutdown, True)

    async def __aenter__(self) -> TagLocator:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    # --- frames ---------------------------------------------------------------------------
    def detect_frame(self, frame: Frame) -> FrameTags:
        """Detect in one frame (blocking: call from a worker thread)."""
        grey = as_grey(frame.image)
        sightings = self._detector.detect(grey)
        level = float(grey[::8, ::8].mean())
        return FrameTags(frame.seq, frame.stamp, time.monotonic(), level, sightings)

    async def detect(self, frame: Frame) -> FrameTags:
        """Detect in ``frame`` on the detection thread."""
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(self._executor, self.detect_frame, frame)

    async def detect_frames(self, n: int, *, timeout_s: float | None = None) -> list[FrameTags]:
        """Tags in each of the next ``n`` new frames (never the same frame twice)."""
        out = []
        for _ in range(n):
            frame = await self.camera.next_frame(self._last_seq, timeout_s)
            self._last_seq = frame.seq
            out.append(await self.detect(frame))
        return out

    # --- bodies ---------------------------------------------------------------------------
    async def locate_part(self, frames: int | None = None) -> Located:
        return await self.locate(self.cfg.part_tag, "part", frames)

    async def locate_hole(self, frames: int | None = None) -> Located:
        return await self.locate(self.cfg.hole_tag, "hole", frames)

    async def locate_placed(self, frames: int | None = None) -> tuple[Located, Located]:
        """The part and the hole from the same frames (a verified end's last look). The part's
        tag is taken as seen, without its layout's ``face_normal_in_base``: that is the face's
        normal as the part stands in its holder, not as it lies in the pocket."""
        n = frames or self.cfg.average_frames
        seen = await self.detect_frames(n)
        part = msgspec.structs.replace(self.cfg.part_tag, face_normal_in_base=None)
        return self.fuse(part, "part", seen), self.fuse(self.cfg.hole_tag, "hole", seen)

    async def locate(self, layout: TagLayout, name: str = "", frames: int | None = None) -> Located:
        """The body's pose averaged over ``frames`` frames (default ``average_frames``)."""
        n = frames or self.cfg.average_frames
        seen = await self.detect_frames(n)
        return self.fuse(layout, name or f"tag {layout.tag_id}", seen)

    def fuse(self, layout: TagLayout, name: str, seen: list[FrameTags]) -> Located:
        """Average the layout's tag over ``seen`` frames and place the body (pure, no I/O)."""
        cfg = self.cfg
        n = len(seen)
        cam_poses: list[Array] = []
        base_poses: list[Array] = []
        stamps: list[float] = []
        others: set[int] = set()
        for ft in seen:
            others.update(s.tag_id for s in ft.sightings if s.tag_id != layout.tag_id)
            hit = ft.find(layout.tag_id)
            if hit is None:
                continue
            pose: TagPose | None = estimate_tag_pose(hit.corners, layout.size_m, cfg.intrinsics)
            if pose is None:
                continue
            cam_poses.append(pose.t_cam_tag)
            stamps.append(ft.stamp)
            if self.flange_pose_at is not None:
                flange = self.flange_pose_at(ft.stamp)
                base_poses.append(flange @ self._t_flange_cam @ pose.t_cam_tag)
        located = partial(
            Located, name=name, tag_id=layout.tag_id, frames=n, other_ids=tuple(sorted(others))
        )
        if len(cam_poses) < cfg.min_sightings:
            return located(
                seen=False,
                reason=self._why_not(layout.tag_id, seen, len(cam_poses), others),
                sightings=len(cam_poses),
                used=0,
            )
        max_m, max_rad = cfg.outlier_mm / 1000, np.radians(cfg.outlier_deg)
        avg_cam = average_poses(cam_poses, max_m, max_rad)
        t_base_tag = t_base_body = None
        chosen = avg_cam
        prior_deg = 0.0
        if base_poses:
            chosen = average_poses(base_poses, max_m, max_rad)
            t_base_tag = chosen.t
            if layout.face_normal_in_base is not None:
                t_base_tag, prior_deg = face_along(t_base_tag, layout.face_normal_in_base)
            t_base_body = t_base_tag @ pose_to_matrix(layout.body_in_tag)
        if len(chosen.inliers) < cfg.min_sightings:
            return located(
                seen=False,
                reason=(
                    f"tag {layout.tag_id}: sightings disagree, only {len(chosen.inliers)} of "
                    f"{len(cam_poses)} within {cfg.outlier_mm} mm / {cfg.outlier_deg}° of the "
                    f"median (need {cfg.min_sightings})"
                ),
                sightings=len(cam_poses),
                used=len(chosen.inliers),
            )
        return located(
            seen=True,
            reason="",
            sightings=len(cam_poses),
            used=len(chosen.inliers),
            t_cam_tag=avg_cam.t,
            t_base_tag=t_base_tag,
            t_base_body=t_base_body,
            spread_mm=chosen.spread_m * 1000,
            spread_deg=float(np.degrees(chosen.spread_rad)),
            normal_correction_deg=prior_deg,
            stamp=float(np.mean([stamps[i] for i in chosen.inliers])),
        )

    def _why_not(self, tag_id: int, seen: list[FrameTags], hits: int, others: set[int]) -> str:
        n = len(seen)
        black = sum(ft.black for ft in seen)
        need = self.cfg.min_sightings
        if n and black == n:
            return f"tag {tag_id} not seen: all {n} frames black (camera covered or dead?)"
        parts = [f"tag {tag_id} not seen: in {hits} of {n} frames, need {need}"]
        if black:
            parts.append(f"{black} frames black")
        if others:
            parts.append(f"saw other ids {sorted(others)} (wrong tag, or wrong tag_id in config?)")
        return "; ".join(parts)
