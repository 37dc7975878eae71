"""What the primary interface says about the arm: KINEMATICS_INFO and CONFIGURATION_DATA.

Two ROBOT_STATE sub-packages (types 5 and 6), laid out as URCL's ``kinematics_info`` and
``configuration_data`` parse them (big-endian):

* KINEMATICS_INFO: ``uint32 checksum[6]``, ``double dh_theta[6], dh_a[6], dh_d[6],
  dh_alpha[6]``, ``uint32 calibration_status``;
* CONFIGURATION_DATA: per joint ``double min, max`` (position limits), then per joint
  ``double max_speed, max_acceleration``, ``double v_joint_default, a_joint_default,
  v_tool_default, a_tool_default, eq_radius``, ``double dh_a[6], dh_d[6], dh_alpha[6],
  dh_theta[6]``, ``int32 masterboard_version, controller_box_type, robot_type,
  robot_sub_type``.

The fake's arm is uncalibrated: its DH values are the model's published ones. The checksums,
the calibration status, the masterboard version, the controller box type, the sub-type, the
joint acceleration limits and the equivalent radius are the fake's own placeholders (no
client we know reads them); the defaults are URScript's (movej a 1.4, v 1.05; movel a 1.2,
v 0.25).
"""

from __future__ import annotations

import math
import struct
import zlib

from sdi_hw.fakes.ur.models import ALPHA, RobotModel

KINEMATICS_INFO = 5
CONFIGURATION_DATA = 6

#: The joint acceleration limit the fake reports (rad/s²).
JOINT_ACCEL_LIMIT = 40.0
#: URScript's defaults: movej v, a (rad/s, rad/s²), movel v, a (m/s, m/s²).
DEFAULTS = (1.05, 1.4, 0.25, 1.2)
EQ_RADIUS_M = 1.0
MASTERBOARD_VERSION = 0
CONTROLLER_BOX_TYPE = 0
ROBOT_SUB_TYPE = 0
CALIBRATION_STATUS = 0


def _sub(sub_type: int, body: bytes) -> bytes:
    return struct.pack(">IB", 5 + len(body), sub_type) + body


def kinematics_info(model: RobotModel) -> bytes:
    """The KINEMATICS_INFO sub-package (header included)."""
    checksum = zlib.crc32(model.name.encode())
    body = struct.pack(">6I", *([checksum] * 6))
    body += struct.pack(">24d", *([0.0] * 6), *model.a, *model.d, *ALPHA)
    return _sub(KINEMATICS_INFO, body + struct.pack(">I", CALIBRATION_STATUS))


def configuration_data(model: RobotModel) -> bytes:
    """The CONFIGURATION_DATA sub-package (header included)."""
    limits = [v for _ in range(6) for v in (-2 * math.pi, 2 * math.pi)]
    speeds = [v for deg in model.qd_max_deg_s for v in (math.radians(deg), JOINT_ACCEL_LIMIT)]
    body = struct.pack(">12d", *limits) + struct.pack(">12d", *speeds)
    body += struct.pack(">5d", *DEFAULTS, EQ_RADIUS_M)
    body += struct.pack(">24d", *model.a, *model.d, *ALPHA, *([0.0] * 6))
    body += struct.pack(
        ">4i", MASTERBOARD_VERSION, CONTROLLER_BOX_TYPE, model.robot_type, ROBOT_SUB_TYPE
    )
    return _sub(CONFIGURATION_DATA, body)


def arm_subpackages(model: RobotModel) -> bytes:
    """Both sub-packages, as every ROBOT_STATE of the fake carries them."""
    return kinematics_info(model) + configuration_data(model)
