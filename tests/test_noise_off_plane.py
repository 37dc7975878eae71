"""Noise off the plane (issue 18): the arm's positioning error, the part's play in its holder,
the open hole's missing side walls, and their draws in ``sdi trials``."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sdi_hw.cli import trials as tr
from sdi_hw.config import load_scenario, scenario_names, variant_names
from sdi_hw.errors import ConfigError
from sdi_hw.fakes import cell_cli
from sdi_hw.fakes.variation import Variation
from sdi_hw.fakes.world.arm_error import MOVE_GAP_S, SLEW_M_S, ArmError, ArmErrorSpec
from sdi_hw.fakes.world.contact import load_contact_params
from sdi_hw.fakes.world.mujoco_world import MujocoWorld
from sdi_hw.fakes.world.scene import HOLDER_CLEARANCE_M, CellLayout, build_scene, part_play


def test_off_plane_draws_are_seeded_and_within_their_stated_bounds() -> None:
    a = [tr.trial_draw(11, i) for i in range(60)]
    assert a[5] == tr.trial_draw(11, 5) and a[0] != tr.trial_draw(12, 0)
    for d in a:
        assert all(abs(v) <= tr.ARM_OFFSET_MM for v in d.arm_offset_mm)
        assert d.arm_move_mm == tr.ARM_MOVE_MM
        assert tr.ARM_OFFSET_MM + tr.ARM_MOVE_MM <= 0.1  # the paper's ± 0.1 mm in all
        assert all(abs(v) <= tr.PART_PLAY for v in d.part_play)
    spread = np.array([d.arm_offset_mm for d in a])
    assert (spread.max(axis=0) - spread.min(axis=0) > tr.ARM_OFFSET_MM).all()  # really drawn
    b = tr.bounds()
    assert b["arm_offset_mm"] == [-tr.ARM_OFFSET_MM, tr.ARM_OFFSET_MM] and "sources" in b


def test_a_draw_reaches_the_simulated_cell_as_its_variation() -> None:
    import argparse

    d = tr.trial_draw(3, 2)
    p = argparse.ArgumentParser()
    cell_cli.add_arguments(p)
    args = p.parse_args(d.sim_args())
    assert tuple(args.arm_offset_mm) == pytest.approx(d.arm_offset_mm, abs=1e-5)
    assert args.arm_move_mm == pytest.approx(d.arm_move_mm)
    assert tuple(args.part_play) == pytest.approx(d.part_play, abs=1e-4)
    assert args.side_walls is None


def test_the_arm_error_draws_per_move_from_its_seed_and_slews_within_bounds() -> None:
    spec = ArmErrorSpec((5e-5, -5e-5, 2e-5), 5e-5, seed=9)
    e1, e2 = ArmError(spec), ArmError(spec)
    dt, seen = 0.002, []
    for e in (e1, e2):
        out = []
        t = 0.0
        for _move in range(4):
            for _ in range(20):  # a move: commands every step
                e.commanded(t)
                out.append(e.step(dt).copy())
                t += dt
            t += MOVE_GAP_S  # then at rest
        seen.append(np.array(out))
    assert e1.moves == 4
    assert np.array_equal(seen[0], seen[1])  # the same seed, the same errors
    steps = np.abs(np.diff(seen[0], axis=0))
    assert steps.max() <= SLEW_M_S * dt + 1e-12  # no jolt
    assert np.abs(seen[0]).max() <= 1e-4 + 1e-12  # within ± 0.1 mm
    assert ArmError(ArmErrorSpec(seed=10)).report()["moves"] == 0


@pytest.mark.parametrize(
    "spec", [{"per_move_m": -1e-5}, {"per_move_m": float("nan")}, {"offset_m": (0.0, 0.0)}]
)
def test_a_bad_arm_error_is_refused(spec: dict) -> None:
    with pytest.raises(ConfigError):
        ArmErrorSpec(**spec)


def test_the_world_moves_the_flange_off_the_command_but_reports_the_command() -> None:
    offset = (1e-4, -1e-4, 5e-5)
    plain = MujocoWorld("card")
    off = MujocoWorld("card", arm_error=ArmErrorSpec(offset, 0.0, seed=1))
    for w in (plain, off):
        w.step_for(0.3)
    assert np.array_equal(off.flange_pose(), plain.flange_pose())  # what the controller told
    shift = off.tool_pose()[:3, 3] - plain.tool_pose()[:3, 3]
    assert shift == pytest.approx(np.array(offset), abs=1e-5)
    assert off.arm_error is not None and off.arm_error.report()["offset_mm"] == [0.1, -0.1, 0.05]


def test_the_part_stands_in_its_holders_play_and_bad_play_is_refused() -> None:
    sc = load_scenario("card")
    params = load_contact_params()
    nominal = build_scene(sc, params)
    moved = build_scene(sc, params, CellLayout(part_play=(1.0, -1.0)))
    rel = np.linalg.inv(nominal.t_base_part_home) @ moved.t_base_part_home
    dx, yaw = part_play((1.0, -1.0), 0.005, 0.040)
    assert dx == pytest.approx(HOLDER_CLEARANCE_M / 2) and yaw == pytest.approx(-0.02)
    assert rel[0, 3] == pytest.approx(dx) and np.arctan2(rel[1, 0], rel[0, 0]) == pytest.approx(yaw)
    # both at their bounds, the part's corners stay between the jaws
    assert abs(dx) + 0.020 * abs(np.sin(yaw)) + 0.0025 * np.cos(yaw) <= 0.0025 + HOLDER_CLEARANCE_M
    world = MujocoWorld(sc, layout=CellLayout(part_play=(1.0, -1.0)))
    world.step_for(0.3)
    assert world.snapshot().part_dropped is False
    with pytest.raises(ConfigError, match="fractions in"):
        part_play((1.5, 0.0), 0.005, 0.04)


def _geoms(scenario: object) -> set[str]:
    scene = build_scene(scenario, load_contact_params())  # type: ignore[arg-type]
    m = mujoco.MjModel.from_xml_string(scene.xml)
    return {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, i) for i in range(m.ngeom)}


def test_an_open_hole_has_no_side_walls_and_the_lego_has_one() -> None:
    walled = _geoms(load_scenario("lego"))
    open_ = _geoms(load_scenario("lego_open"))
    assert {"hole_wall_left", "hole_wall_right"} <= walled
    assert not {"hole_wall_left", "hole_wall_right"} & open_
    assert {"hole_floor", "hole_wall_corner", "hole_wall_far"} <= open_
    sc = load_scenario("lego_open")
    assert sc.hole.side_walls is False and sc.hole.width_mm == 26 and sc.name == "lego_open"
    assert sc.plan == load_scenario("lego").plan
    # the variant is no row of Table I; the walls are the simulated cell's option too
    assert "lego_open" not in scenario_names() and "lego_open" in variant_names()
    v = Variation(side_walls=True).world_scenario("lego_open")
    assert v.hole.side_walls is True


def test_an_unknown_scenario_names_the_variants_too() -> None:
    with pytest.raises(ConfigError, match="lego_open"):
        load_scenario("lego_shut")
    with pytest.raises(ConfigError, match="side_walls"):
        load_scenario("card", {"hole": {"side_walls": "no"}})


async def test_the_simulated_cell_applies_a_draw_and_reports_it() -> None:
    """A trial's draw on a running cell (no drivers): the arm's error applied in the world, the
    open hole built as the option says, and the final report's cause and error."""
    import asyncio

    from sdi_hw.fakes.cell import SimCell

    d = tr.trial_draw(5, 0)
    v = Variation(
        arm_offset_mm=d.arm_offset_mm,
        arm_move_mm=d.arm_move_mm,
        part_play=d.part_play,
        side_walls=False,
        seed=d.seed,
    )
    async with asyncio.timeout(60), SimCell("lego", variation=v) as cell:
        m = cell.world.model
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "hole_wall_left") == -1
        report = cell.final_report()
    assert report["arm_error"]["offset_mm"] == pytest.approx(list(d.arm_offset_mm), abs=1e-3)
    assert report["world"]["cause"] is None and report["world"]["events"] == {}
