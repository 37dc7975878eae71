"""Which arm the controller drives: its ``get robot model`` and its software's series, held
against the cell file's ``[ur] model``."""

from __future__ import annotations

from sdi_hw.drivers.ur.dashboard import DashboardClient
from sdi_hw.drivers.ur.errors import ControllerRefused, ModelMismatch, UnsupportedModel
from sdi_hw.drivers.ur.kinematics import ArmModel, arm_model, reported_model
from sdi_hw.drivers.ur.rtde.codec import ControllerVersion


async def identify_model(
    dashboard: DashboardClient, version: ControllerVersion, configured_name: str | None
) -> ArmModel:
    """The arm the controller reports (``get robot model``, its series from the software
    version); ``ModelMismatch`` when the cell file names another."""
    configured = None if configured_name is None else arm_model(configured_name)
    try:
        said = await dashboard.robot_model()
    except ControllerRefused as exc:  # software before 3.12 / 5.6 has no such command
        if configured is None:
            raise UnsupportedModel(
                f"the controller (software {version}) does not report its arm ({exc}): "
                "set [ur] model in the cell file"
            ) from None
        return configured
    model = reported_model(said, version.major)
    if configured is not None and configured != model:
        raise ModelMismatch(
            f"the controller reports a {model.name} ('get robot model': {said}, software "
            f"{version}) but the cell file's [ur] model is {configured.name}"
        )
    return model
