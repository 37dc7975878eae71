"""The MJCF of the simulated cell, built from a scenario (part, gripper, hole, friction).

What is in it, in the robot base frame (z up):

- a table plane ``TABLE_DROP_M`` below the working surface, to catch a dropped part;
- the part holder: a pedestal whose top is the working surface and two jaws that keep the part
  standing (the paper's procedure starts with the part upright in a holder);
- the part: a box (thickness × width × length) on a free joint; its frame has its origin at the
  lower tip centre, x across the thickness, y across the width, z along the length;
- the hole fixture, built in the hole frame (origin at the corner G, x along the floor into the
  hole, z out of the hole): a floor plate, four walls whose tops are the rims, in a level
  surface or in a vertical wall (``TaskFrame.level`` / ``TaskFrame.vertical``);
- the tool: a mocap body (the commanded flange), a free ``flange`` body welded to it softly
  (its frame at the TCP, the weld anchored at the flange: see the note on free bodies' frames),
  and under it the ``tool`` body (sensor site ``ft`` at the flange origin, palm, two finger pads
  on slide joints along the tool x axis: finger #1 at −x, finger #2 at +x, fingertips
  at the nominal TCP, ``NOMINAL_TCP``, 212 mm along the tool z axis);
- AprilTags as thin visual-only plates on the part and beside the hole;
- the dry cell's receptacle: a spring terminal at G (``SpringTerminal``, a plate on a sprung
  slide joint) that the cell must compress to lie in the pocket; the container lid's hole: a
  low lip at G instead of a corner wall (``hole.lip_mm`` tall); the lego's open hole
  (``hole.side_walls = false``, the paper's lego setup): no walls across the plane, the floor
  running on sideways at floor level.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sdi_hw.config import Scenario
from sdi_hw.config.camera import CharucoBoardSpec
from sdi_hw.config.ur import NOMINAL_TCP
from sdi_hw.errors import ConfigError
from sdi_hw.fakes.world.base import Array
from sdi_hw.fakes.world.contact import ContactParams
from sdi_hw.fakes.world.mjcf import axial as _axial
from sdi_hw.fakes.world.mjcf import box as _box
from sdi_hw.fakes.world.mjcf import quat as _quat
from sdi_hw.fakes.world.mjcf import v as _v
from sdi_hw.fakes.world.spring_terminal import (
    SHORT_AT_REST_M,
    SpringTerminal,
    spring_terminal_of,
    spring_terminal_xml,
)
from sdi_hw.geometry import TaskFrame, hole_pose_matrix, invert, se3

__all__ = ["SHORT_AT_REST_M", "CellLayout", "Scene", "SpringTerminal", "build_scene"]

#: The table plane lies this far below the working surface: it only catches a dropped part.
TABLE_DROP_M = 0.05
#: Gap between the part and each holder jaw (m): a loose fit, so the grasp lifts it freely.
HOLDER_CLEARANCE_M = 0.0008
HOLDER_JAW_HEIGHT_M = 0.015
HOLDER_JAW_THICKNESS_M = 0.01
#: Rim / wall width around the hole (m) and the floor plate's thickness.
HOLE_RIM_M = 0.06
HOLE_PLATE_M = 0.01
#: The palm's half depth across the fingers (m); how far behind the fingertips it sits, and its
#: width, are the scenario's gripper's (``palm_above_tips_mm``, ``max_opening_mm``).
PALM_HALF_Y_M = 0.03
#: Where the tool's mass sits along the tool axis (m from the flange): the 2F-85's centre of
#: mass is about a third of the way from its base to its fingertips.
TOOL_COM_Z_M = 0.075
#: Mass of the flange side of the sensor (not measured by it).
FLANGE_MASS_KG = 0.3
#: The fingertips start at least this far above the part's top edge (m).
START_CLEARANCE_M = 0.05
#: Tag plates are this thick (m) and stand this far off the face they are on.
TAG_THICKNESS_M = 0.0002

# Where the free bodies' frames are (a numerical choice, not a physical one). MuJoCo integrates
# a free body's position linearly from its origin's velocity, so while the hand turns at ω two
# free bodies held together by friction alone (friction is a velocity constraint, nothing pulls
# a position error back) drift apart by |origin1 - origin2| * (ω dt)^2 / 2 per step, along the
# line between their origins. With the gripper's free body at the flange and the part's at its
# lower tip (0.29 m apart for the card held at δ0) the view move of ``sdi run`` (140° at up to
# 5 rad/s) pushed the card 3.0 mm out of the grasp towards the fingertips at any grip force,
# friction, cone, impratio or noslip (measured: drift rate 8.5 mm/s at 5.4 rad/s, gravity off
# alike); in a real 2F-85 grasp it would not move (it needs ~0.02 N of ~40 N of friction).
# So the gripper's free body has its origin at the fingertips (TCP) and the part's at its
# centre: 3.0 -> 0.34 mm (measured) for the same move, ~ the 32 mm between TCP and the card's
# centre. The weld keeps its anchor at the flange, so the arm's compliance is unchanged
# (measured at the TCP: 44.7 N/mm across, 69.3 N/mm along the tool axis, before and after).


def part_play(play: tuple[float, float], thickness_m: float, width_m: float) -> tuple[float, float]:
    """The part's offset across its thickness (m) and yaw (rad) in its holder for ``play``
    (fractions in [-1, 1]): half the jaws' clearance each way for the offset, and the yaw whose
    half-width swing takes the other half (c / w), so both at their bounds still fit between the
    jaws (offset + w/2 · yaw ≤ c)."""
    del thickness_m  # the play is the clearance's, whatever the part's thickness
    if len(play) != 2 or not all(-1.0 <= f <= 1.0 for f in play):
        raise ConfigError(f"part play {play!r}: two fractions in [-1, 1] (offset, yaw)")
    return play[0] * HOLDER_CLEARANCE_M / 2, play[1] * HOLDER_CLEARANCE_M / width_m


def _yaw(a: float) -> Array:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _tool_down(x: float, y: float, z: float) -> Array:
    """A flange pose with the tool pointing straight down (flange z along base −z)."""
    return se3(np.diag([1.0, -1.0, -1.0]), (x, y, z))


@dataclass(frozen=True)
class CellLayout:
    """Where things stand in the base frame (m, rad); the defaults match ``KinematicWorld``."""

    #: Lower tip centre of the part standing in its holder (z is the working surface).
    part_home: tuple[float, float, float] = (0.45, -0.25, 0.0)
    #: Heading about +z of the part's thickness axis (its x axis) in the holder.
    part_heading_rad: float = 0.0
    #: Level hole: G's (x, y); its z is the working surface minus the hole depth.
    hole_corner_xy: tuple[float, float] = (0.45, 0.15)
    hole_heading_rad: float = 0.0
    #: Vertical hole: G (the hole's lower corner) and the wall face's outward normal.
    wall_corner: tuple[float, float, float] = (0.75, 0.0, 0.20)
    wall_out: tuple[float, float, float] = (-1.0, 0.0, 0.0)
    #: The flange's start height (tool down above the part), raised for tall parts.
    flange_home_z: float = 0.5
    #: Camera optical frame in the flange frame (looks along the tool axis, beside the tool).
    cam_in_flange: Array = field(default_factory=lambda: se3(None, (0.0, -0.08, 0.05)))
    part_tag_id: int = 1
    part_tag_size_m: float = 0.02
    hole_tag_id: int = 2
    hole_tag_size_m: float = 0.03
    #: The fingertips' midpoint (TCP) in the flange frame (m); None: the nominal TCP's
    #: (``sdi_hw.config.ur.NOMINAL_TCP``; a perturbed cell, ``fakes.perturb``, moves it).
    tcp_in_flange_m: tuple[float, float, float] | None = None
    #: The payload below the sensor (the gripper): its mass (kg) and centre of mass in the
    #: sensor frame (m); None: the scenario's gripper mass, its palm's mass at
    #: ``TOOL_COM_Z_M``. The palm's inertial is set so that the whole tool has exactly these.
    payload_kg: float | None = None
    payload_cog_m: tuple[float, float, float] | None = None
    #: Where the part sits in its holder's play (``part_play``): across its thickness and its
    #: yaw about the vertical, each a fraction in [-1, 1] of what ``HOLDER_CLEARANCE_M`` allows.
    part_play: tuple[float, float] = (0.0, 0.0)
    #: The ChArUco board lying on the table (``sdi calibrate camera``, ``hand-eye``; only the
    #: webcam fake draws it, the MJCF has no geom for it: it touches nothing): its
    #: sheet's centre (x, y) and the heading of its x axis about +z; clear of the part, the
    #: hole and the vertical wall, well inside the arm's reach from above (views around it
    #: reach 0.3 m further out).
    board: CharucoBoardSpec = field(default_factory=CharucoBoardSpec)
    board_center_xy: tuple[float, float] = (0.3, -0.55)
    board_heading_rad: float = 0.0


@dataclass(frozen=True)
class Scene:
    """The MJCF text and the frames the world needs to interpret it."""

    xml: str
    scenario: Scenario
    layout: CellLayout
    params: ContactParams
    t_base_hole: Array
    task_frame: TaskFrame
    t_base_part_home: Array
    t_base_flange_home: Array
    #: Fingertip centre (the TCP) in the flange frame.
    t_flange_tcp: Array
    #: Tag poses in their body's frame (part frame; hole frame).
    t_part_tag: Array
    t_hole_tag: Array
    part_dims_m: tuple[float, float, float]  # thickness, width, length
    hole_dims_m: tuple[float, float, float]  # floor, width, depth
    tool_mass_kg: float
    #: The part body's frame in the part frame (MuJoCo's body sits at the part's centre).
    t_part_body: Array = field(default_factory=lambda: np.eye(4))
    #: The calibration board's sheet (``base.PrintedBoard``'s frame) in base.
    t_base_board: Array = field(default_factory=lambda: np.eye(4))


def task_frame_of(scenario: Scenario, layout: CellLayout) -> TaskFrame:
    """The task plane of the scenario's hole, placed where the layout puts it."""
    if scenario.hole.orientation == "vertical":
        return TaskFrame.vertical(layout.wall_corner, layout.wall_out)
    depth = scenario.hole.depth_mm / 1000
    corner = (*layout.hole_corner_xy, layout.part_home[2] - depth)
    return TaskFrame.level(corner, layout.hole_heading_rad)


def _tag_on_face(center: Array, outward: Array, right: Array) -> Array:
    """A tag frame on a face, as ``docs/camera.md`` defines it: origin at the printed centre,
    z out of the printed face, x right and y up as printed. The print sits on a plate
    ``TAG_THICKNESS_M`` proud of the face."""
    z = np.asarray(outward, float)
    x = np.asarray(right, float)
    y = np.cross(z, x)
    return se3(np.column_stack([x, y, z]), np.asarray(center, float) + z * TAG_THICKNESS_M)


def board_pose(layout: CellLayout) -> Array:
    """The board's frame in base: lying face up on the table, a print's thickness above it."""
    c, s = np.cos(layout.board_heading_rad), np.sin(layout.board_heading_rad)
    z = layout.part_home[2] - TABLE_DROP_M + TAG_THICKNESS_M
    return se3([[c, -s, 0], [s, c, 0], [0, 0, 1]], (*layout.board_center_xy, z))


def _tag_geom(name: str, t_body_tag: Array, size: float) -> str:
    c = t_body_tag[:3, 3] - t_body_tag[:3, 2] * (TAG_THICKNESS_M / 2)
    return (
        f'<geom name="{name}" type="box" pos="{_v(*c)}" quat="{_quat(t_body_tag[:3, :3])}" '
        f'size="{_v(size / 2, size / 2, TAG_THICKNESS_M / 2)}" contype="0" conaffinity="0" '
        f'group="2" rgba="0.1 0.1 0.1 1" mass="0"/>'
    )


#: The container's extrusion at G (``hole.corner = "extrusion"``, the container lid): no
#: concave corner, a lip along the container's edge that the lid's rim channel fits over
#: (Section V-C). A food container's lip: about 3 mm wide and ``hole.lip_mm`` tall (3 mm, the
#: scenario's: the planner places G against the same top edge). Beyond it (away from the hole)
#: the container's edge is at floor level: there is no wall to find.
EXTRUSION_WIDTH_M = 0.003


#: Friction of a vertical hole's ledge (its corner wall, under the pocket) when the scenario's
#: mu_g is lower: printed plastic on printed plastic, the low end of 0.2-0.4. The ledge carries
#: the part's weight once it is in the pocket; at mu_g = 0 (the planner's conservative bound on
#: G, used as every hole surface's friction) the part stands on its 5 mm end on a frictionless
#: shelf: nothing damps a sideways drift, and the card released flat in the pocket slid out
#: along the ledge at ~1 mm/s and toppled out to the table (in direct drive and through
#: ``sdi run``, whatever the opening speed). A level hole's floor carries the weight with the
#: normal force alone and keeps mu_g.
VERTICAL_LEDGE_MU = 0.2


def _ledge_attr(hole: Any, mu_g: float, fric: Any, attr: str) -> str:
    """The corner wall's contact attributes: the hole's, but a vertical hole's ledge carries
    the part's weight and gets at least ``VERTICAL_LEDGE_MU``."""
    if hole.orientation != "vertical" or mu_g >= VERTICAL_LEDGE_MU:
        return attr
    return f'{fric(VERTICAL_LEDGE_MU)} priority="1" rgba="0.55 0.6 0.7 1"'


def _corner_geom(
    kind: str, rim: float, w_h: float, depth: float, attr: str, lip: float = 0.0
) -> str:
    """The hole's side at G: a wall as deep as the hole (a concave corner), or the lid's
    extrusion (a low lip ``lip`` m tall; named ``hole_wall_corner`` too, it is what G is found
    against)."""
    if kind == "extrusion":
        return _box(
            "hole_wall_corner",
            (-EXTRUSION_WIDTH_M, -w_h / 2 - rim, 0),
            (0, w_h / 2 + rim, lip),
            attr,
        )
    return _box("hole_wall_corner", (-rim, -w_h / 2 - rim, 0), (0, w_h / 2 + rim, depth), attr)


def nominal_tool_cog(scenario: Scenario, params: ContactParams) -> tuple[float, float, float]:
    """The nominal tool's centre of mass in the sensor frame (m): the palm's at
    ``TOOL_COM_Z_M``, the two pads' midway between them at the fingers' middle."""
    grip, pad_mass = scenario.gripper, params.fingers.pad_mass_kg
    pad_z = NOMINAL_TCP[2] - grip.finger_length_mm / 2000
    z = ((grip.mass_kg - 2 * pad_mass) * TOOL_COM_Z_M + 2 * pad_mass * pad_z) / grip.mass_kg
    return 0.0, 0.0, z


def build_scene(
    scenario: Scenario, params: ContactParams, layout: CellLayout | None = None
) -> Scene:
    """The MJCF of the cell for ``scenario``, with frames for the world to read it by."""
    lay = layout or CellLayout()
    part, grip, hole, fr = scenario.part, scenario.gripper, scenario.hole, scenario.friction
    t_p, w_p, l_p = part.thickness_mm / 1000, part.width_mm / 1000, part.length_mm / 1000
    floor, w_h, depth = hole.floor_mm / 1000, hole.width_mm / 1000, hole.depth_mm / 1000
    f_len, f_th = grip.finger_length_mm / 1000, grip.finger_thickness_mm / 1000
    f_w = grip.finger_width_mm / 1000
    tcp_x, tcp_y, tip_z = lay.tcp_in_flange_m or NOMINAL_TCP[:3]
    max_open = grip.max_opening_mm / 1000
    op, ct, wd, fg, fx = params.option, params.contact, params.weld, params.fingers, params.friction
    surface = lay.part_home[2]

    frame = task_frame_of(scenario, lay)
    t_base_hole = hole_pose_matrix(frame)
    t_holder = se3(_yaw(lay.part_heading_rad), lay.part_home)
    dx, yaw = part_play(lay.part_play, t_p, w_p)
    t_base_part = t_holder @ se3(_yaw(yaw), (dx, 0.0, 0.0))
    # Start above the part, whatever its length (the lid is 385 mm tall in its holder).
    home_z = max(lay.flange_home_z, surface + l_p + tip_z + START_CLEARANCE_M)
    t_flange_home = _tool_down(lay.part_home[0], lay.part_home[1], home_z)
    t_flange_tcp = se3(None, (tcp_x, tcp_y, tip_z))
    # The part body's frame at the part's centre (see the note on free bodies' frames).
    t_part_body = se3(None, (0.0, 0.0, l_p / 2))

    def fric(mu: float) -> str:
        return f'friction="{_v(max(mu, 1e-6), fx.torsional, fx.rolling)}"'

    # The hole's surfaces have priority so mu_g is the friction of any contact with them.
    hole_attr = f'{fric(fr.mu_g)} priority="1" rgba="0.55 0.6 0.7 1"'
    if fr.mu_g == 0.0:
        hole_attr += ' condim="1"'
    r_ = HOLE_RIM_M
    hole_geoms = [
        _box(
            "hole_floor",
            (-r_, -w_h / 2 - r_, -HOLE_PLATE_M),
            (floor + r_, w_h / 2 + r_, 0),
            hole_attr,
        ),
        _corner_geom(
            hole.corner,
            r_,
            w_h,
            depth,
            _ledge_attr(hole, fr.mu_g, fric, hole_attr),
            lip=hole.lip_mm / 1000,
        ),
        _box(
            "hole_wall_far", (floor, -w_h / 2 - r_, 0), (floor + r_, w_h / 2 + r_, depth), hole_attr
        ),
    ]
    if hole.side_walls:  # the walls across the plane (``hole.side_walls = false``: none)
        hole_geoms += [
            _box("hole_wall_left", (0, w_h / 2, 0), (floor, w_h / 2 + r_, depth), hole_attr),
            _box("hole_wall_right", (0, -w_h / 2 - r_, 0), (floor, -w_h / 2, depth), hole_attr),
        ]
    # Hole tag on the rim beside the hole, facing out of the hole; part tag on its upper (−x)
    # face -- the face finger #1 holds, which stays up through the whole insertion.
    t_hole_tag = _tag_on_face(
        np.array([floor / 2, -(w_h / 2 + r_ / 2), depth]),
        np.array([0, 0, 1.0]),
        np.array([1.0, 0, 0]),
    )
    t_part_tag = _tag_on_face(
        np.array([-t_p / 2, 0.0, 0.7 * l_p]), np.array([-1.0, 0, 0]), np.array([0, -1.0, 0])
    )
    hole_geoms.append(_tag_geom("tag_hole", t_hole_tag, lay.hole_tag_size_m))
    spring = spring_terminal_of(scenario)
    if spring is not None:
        hole_geoms.append(spring_terminal_xml(spring, w_h, depth, hole_attr, ct.solref, ct.solimp))

    jaw_x = t_p / 2 + HOLDER_CLEARANCE_M
    hy = w_p / 2 + 0.005
    holder_attr = f'{fric(fx.holder)} rgba="0.4 0.4 0.4 1"'
    holder_geoms = [
        _box(
            "holder_base", (-0.04, -hy - 0.01, -TABLE_DROP_M), (0.04, hy + 0.01, 0.0), holder_attr
        ),
        _box(
            "holder_jaw1",
            (-jaw_x - HOLDER_JAW_THICKNESS_M, -hy, 0),
            (-jaw_x, hy, HOLDER_JAW_HEIGHT_M),
            holder_attr,
        ),
        _box(
            "holder_jaw2",
            (jaw_x, -hy, 0),
            (jaw_x + HOLDER_JAW_THICKNESS_M, hy, HOLDER_JAW_HEIGHT_M),
            holder_attr,
        ),
    ]

    pad_z = tip_z - f_len / 2
    palm_lo, palm_hi = 0.04, tip_z - grip.palm_above_tips_mm / 1000
    palm_half_x = max_open / 2 + f_th
    tool_mass = grip.mass_kg if lay.payload_kg is None else lay.payload_kg
    m_palm = tool_mass - 2 * fg.pad_mass_kg
    palm_com = f"0 0 {TOOL_COM_Z_M}"
    if lay.payload_cog_m is not None:
        # The pads' centre of mass is midway between them (they move symmetrically).
        pads = 2 * fg.pad_mass_kg * np.array([tcp_x, tcp_y, pad_z])
        palm_com = _v(*(tool_mass * np.asarray(lay.payload_cog_m) - pads) / m_palm)

    tf = t_flange_home
    t_base_board = board_pose(lay)
    part_q = _quat(t_base_part[:3, :3])
    xml = f"""
<mujoco model="sdi_cell_{scenario.name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{op.timestep_s}" integrator="{op.integrator}" cone="{op.cone}"
          impratio="{op.impratio}" solver="{op.solver}" iterations="{op.iterations}"
          tolerance="{op.tolerance}" noslip_iterations="{
        op.noslip_iterations
    }" gravity="0 0 -9.81"/>
  <default>
    <geom solref="{_v(*ct.solref)}" solimp="{_v(*ct.solimp)}" margin="{ct.margin_m}"
          condim="3" {fric(fx.part)}/>
  </default>
  <worldbody>
    <geom name="table" type="plane" pos="0 0 {surface - TABLE_DROP_M}" size="2 2 0.1"
          {fric(fx.table)} rgba="0.8 0.8 0.75 1"/>
    <body name="holder" pos="{_v(*t_holder[:3, 3])}" quat="{_quat(t_holder[:3, :3])}">
      {"".join(holder_geoms)}
    </body>
    <body name="hole" pos="{_v(*t_base_hole[:3, 3])}" quat="{_quat(t_base_hole[:3, :3])}">
      {"".join(hole_geoms)}
    </body>
    <body name="part" pos="{_v(*(t_base_part @ t_part_body)[:3, 3])}" quat="{part_q}">
      <freejoint name="part_free"/>
      <geom name="part" type="box" pos="0 0 0" size="{_v(t_p / 2, w_p / 2, l_p / 2)}"
            mass="{part.mass_kg}" {fric(fx.part)} rgba="0.9 0.5 0.2 1"/>
      {_tag_geom("tag_part", invert(t_part_body) @ t_part_tag, lay.part_tag_size_m)}
    </body>
    <body name="flange_mocap" mocap="true" pos="{_v(*tf[:3, 3])}" quat="{_quat(tf[:3, :3])}"/>
    <body name="flange" pos="{_v(*(tf @ t_flange_tcp)[:3, 3])}" quat="{_quat(tf[:3, :3])}">
      <freejoint name="flange_free"/>
      <inertial pos="{_axial(-tcp_x, -tcp_y, 0.01 - tip_z)}" mass="{FLANGE_MASS_KG}"
                diaginertia="3e-4 3e-4 3e-4"/>
      <body name="tool" pos="{_axial(-tcp_x, -tcp_y, -tip_z)}">
        <site name="ft" pos="0 0 0" size="0.005"/>
        <inertial pos="{palm_com}" mass="{m_palm}" diaginertia="2e-3 2e-3 1e-3"/>
        {
        _box(
            "palm",
            (tcp_x - palm_half_x, tcp_y - PALM_HALF_Y_M, palm_lo),
            (tcp_x + palm_half_x, tcp_y + PALM_HALF_Y_M, palm_hi),
            f'{fric(fx.palm)} mass="0" rgba="0.2 0.2 0.2 1"',
        )
    }
        <body name="pad1" pos="{_axial(tcp_x, tcp_y, pad_z)}">
          <joint name="pad1" type="slide" axis="-1 0 0" range="0 {max_open / 2}"
                 armature="{fg.armature_kg}"/>
          <geom name="pad1" type="box" pos="{-f_th / 2} 0 0" size="{
        _v(f_th / 2, f_w / 2, f_len / 2)
    }"
                mass="{fg.pad_mass_kg}" {fric(fr.mu_a)} priority="2" rgba="0.1 0.1 0.1 1"/>
        </body>
        <body name="pad2" pos="{_axial(tcp_x, tcp_y, pad_z)}">
          <joint name="pad2" type="slide" axis="1 0 0" range="0 {max_open / 2}"
                 armature="{fg.armature_kg}"/>
          <geom name="pad2" type="box" pos="{f_th / 2} 0 0" size="{
        _v(f_th / 2, f_w / 2, f_len / 2)
    }"
                mass="{fg.pad_mass_kg}" {fric(fr.mu_b)} priority="2" rgba="0.85 0.85 0.9 1"/>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="flange" body2="tool"/>
    <exclude body1="tool" body2="pad1"/>
    <exclude body1="tool" body2="pad2"/>
    <exclude body1="pad1" body2="pad2"/>
  </contact>
  <tendon>
    <fixed name="opening"><joint joint="pad1" coef="1"/><joint joint="pad2" coef="1"/></fixed>
  </tendon>
  <equality>
    <weld name="flange_weld" body1="flange_mocap" body2="flange" relpose="0 0 0 1 0 0 0"
          anchor="{_axial(-tcp_x, -tcp_y, -tip_z)}"
          solref="{_v(*wd.solref)}" solimp="{_v(*wd.solimp)}" torquescale="{wd.torquescale}"/>
    <joint name="pads_coupled" joint1="pad1" joint2="pad2"/>
  </equality>
  <actuator>
    <position name="opening" tendon="opening" kp="{fg.kp_n_m}" kv="{fg.kv_n_s_m}"
              ctrlrange="0 {max_open}" forcerange="{-fg.max_force_n} {fg.max_force_n}"/>
  </actuator>
  <sensor>
    <force name="ft_force" site="ft"/>
    <torque name="ft_torque" site="ft"/>
  </sensor>
</mujoco>
"""
    return Scene(
        xml=xml,
        scenario=scenario,
        layout=lay,
        params=params,
        t_base_hole=t_base_hole,
        task_frame=frame,
        t_base_part_home=t_base_part,
        t_base_flange_home=t_flange_home,
        t_flange_tcp=t_flange_tcp,
        t_part_tag=t_part_tag,
        t_hole_tag=t_hole_tag,
        part_dims_m=(t_p, w_p, l_p),
        hole_dims_m=(floor, w_h, depth),
        tool_mass_kg=tool_mass,
        t_part_body=t_part_body,
        t_base_board=t_base_board,
    )
