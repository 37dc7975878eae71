"""``sdi teach``: read the arm's current pose over RTDE and keep it in the cell file.

The operator jogs the arm with the pendant; this only listens: one RTDE connection with an
output recipe (no inputs, no program uploaded, no command), the first fresh state's
``actual_TCP_pose``, ``actual_q`` and ``tcp_offset`` (the TCP the controller used for that
pose), written to ``[poses].NAME`` (``sdi_hw.config.commissioning.TaughtPose``). The poses the
cell needs are ``view_part`` and ``view_hole`` (the hand camera's views of the part's and the
hole's tags) and ``home`` (a safe place to start and end); others may be taught too.
"""

from __future__ import annotations

import datetime as dt
import re
from pathlib import Path

from sdi_hw.calibration.cell_file import update_cell_file
from sdi_hw.calibration.errors import CalibrationError
from sdi_hw.config.cell import load_cell_config
from sdi_hw.config.commissioning import Pose6, TaughtPose
from sdi_hw.drivers.ur.rtde.client import RTDEClient

#: The poses a cell needs (others may be taught as well).
NEEDED = ("view_part", "view_hole", "home")
NAME = re.compile(r"^[a-z][a-z0-9_]{0,39}$")
OUTPUTS = ("timestamp", "actual_TCP_pose", "actual_q", "tcp_offset")
#: A slow stream is plenty for one reading (and a CB3 gives at most 125 Hz).
TEACH_FREQUENCY_HZ = 10.0
#: The first state must come this soon after the handshake (s).
STATE_TIMEOUT_S = 2.0


def check_name(name: str) -> str:
    if not NAME.match(name):
        raise CalibrationError(
            f"pose name {name!r}: lower-case letters, digits and _, starting with a letter "
            f"(the cell needs {', '.join(NEEDED)})"
        )
    return name


async def read_pose(config_path: str | Path) -> TaughtPose:
    """The arm's current pose, read once over RTDE (nothing moves, nothing is uploaded)."""
    cfg = load_cell_config(config_path).ur
    client = RTDEClient(
        cfg.host,
        cfg.rtde_port,
        outputs=OUTPUTS,
        frequency_hz=TEACH_FREQUENCY_HZ,
        connect_timeout_s=cfg.connect_timeout_s,
        reconnect=False,
    )
    async with client:
        state = await client.wait_for(lambda s: True, STATE_TIMEOUT_S)
    return TaughtPose(
        tcp_pose=_six(state.vector("actual_TCP_pose")),
        joints=_six(state.vector("actual_q")),
        tcp_offset=_six(state.vector("tcp_offset")),
        taught_utc=dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
    )


async def teach(config_path: str | Path, name: str) -> TaughtPose:
    """Read the pose and write it to ``[poses].name`` of the cell file (comments kept)."""
    check_name(name)
    pose = await read_pose(config_path)
    update_cell_file(
        config_path,
        {
            ("poses", name): {
                "tcp_pose": list(pose.tcp_pose),
                "joints": list(pose.joints or ()),
                "tcp_offset": list(pose.tcp_offset),
                "taught_utc": pose.taught_utc,
            }
        },
    )
    return pose


def _six(v: tuple[float, ...]) -> Pose6:
    a, b, c, d, e, f = (float(x) for x in v)
    return a, b, c, d, e, f
