"""URScript built-ins of the compliant modes and the wrench: force mode, teach mode,
freedrive, ``zero_ftsensor``, ``ft_rtde_input_enable`` (state in ``fakes/ur/compliance.py``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from sdi_hw.fakes.ur.ports import ScriptHost
from sdi_hw.fakes.ur.urscript.args import vec3, vec6
from sdi_hw.fakes.ur.urscript.errors import ScriptRuntimeError
from sdi_hw.fakes.ur.urscript.interpreter import Builtin

#: get_freedrive_status: normal operation (the fake's arm has no singularity check here).
FREEDRIVE_NORMAL = 0


def _axes(v: Any, what: str) -> list[float]:
    a = vec6(v, what)
    if not np.all((a == 0) | (a == 1)):
        raise ScriptRuntimeError(f"{what} must hold 0 or 1 for each axis")
    return [float(x) for x in a]


def compliance_builtins(c: ScriptHost) -> dict[str, Builtin]:
    """The table's entries for controller ``c``."""

    def force_mode(
        task_frame: Any, selection_vector: Any, wrench: Any, type: Any, limits: Any
    ) -> None:
        c.compliance.set_force_mode(
            list(vec6(task_frame, "task_frame")),
            _axes(selection_vector, "selection_vector"),
            list(vec6(wrench, "wrench")),
            int(type),
            list(vec6(limits, "limits")),
        )

    def teach_mode() -> None:
        c.compliance.set_free("teach", [1.0] * 6)

    def freedrive_mode(freeAxes: Any = None, feature: Any = "base") -> None:
        axes = [1.0] * 6 if freeAxes is None else _axes(freeAxes, "freeAxes")
        if isinstance(feature, str):
            if feature not in ("base", "tool"):
                raise ScriptRuntimeError(f"freedrive_mode: unknown feature {feature!r}")
            frame = None if feature == "base" else list(c.tcp_pose)
        else:
            frame = list(vec6(feature, "feature"))
        c.compliance.set_free("freedrive", axes, frame)

    def ft_rtde_input_enable(
        enable: Any,
        sensor_mass: Any = 0.0,
        sensor_measuring_offset: Any = None,
        sensor_cog: Any = None,
    ) -> None:
        if enable:
            if not float(sensor_mass) >= 0:
                raise ScriptRuntimeError("ft_rtde_input_enable: sensor_mass must be >= 0")
            for v, what in ((sensor_measuring_offset, "offset"), (sensor_cog, "sensor_cog")):
                if v is not None:
                    vec3(v, what)
        c.use_external_ft(bool(enable))

    def set_damping(damping: Any) -> None:
        c.compliance.set_damping(float(damping))

    def set_gain_scaling(scaling: Any) -> None:
        c.compliance.set_gain_scaling(float(scaling))

    return {
        "force_mode": Builtin(force_mode),
        "end_force_mode": Builtin(lambda: c.compliance.end("force")),
        "force_mode_set_damping": Builtin(set_damping),
        "force_mode_set_gain_scaling": Builtin(set_gain_scaling),
        "teach_mode": Builtin(teach_mode),
        "end_teach_mode": Builtin(lambda: c.compliance.end("teach")),
        "freedrive_mode": Builtin(freedrive_mode),
        "end_freedrive_mode": Builtin(lambda: c.compliance.end("freedrive")),
        "get_freedrive_status": Builtin(lambda: FREEDRIVE_NORMAL),
        "zero_ftsensor": Builtin(lambda: c.zero_ft()),
        "ft_rtde_input_enable": Builtin(ft_rtde_input_enable),
        "enable_external_ft_sensor": Builtin(ft_rtde_input_enable),
    }
