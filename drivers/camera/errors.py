"""Errors of the camera driver (all :class:`sdi_hw.errors.SdiError`).

As everywhere in the project, a camera that cannot be had is a ``ConnectionError``
(:class:`CameraOpenError`) and a stream that stops delivering a ``TimeoutError``
(:class:`CameraStalled`)."""

from __future__ import annotations

from sdi_hw.errors import SdiError


class CameraError(SdiError):
    """Root of the camera driver's errors."""


class CameraSourceError(CameraError, ValueError):
    """The source string is neither a V4L2 device, an index nor a supported stream URL."""


class CameraOpenError(CameraError, ConnectionError):
    """The device or stream could not be opened (the capture thread retries it)."""


class CameraStalled(CameraError, TimeoutError):
    """No new frame arrived in time (after the capture's own reconnect attempts)."""


class BadImage(CameraError, ValueError):
    """An image handed to the detector is not an 8-bit grey or BGR frame."""


class PoseUnavailable(CameraError, LookupError):
    """No flange pose is known for a frame's timestamp (outside the pose history)."""
