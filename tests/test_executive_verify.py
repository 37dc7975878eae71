"""The verified end (issue 16, item 4): the last look's checks on their own (the part's box
against the pocket from the two tags, the retreat's wrench), the executive ending ``done`` or
``unverified`` on the doubles, and what ``sdi run`` and ``sdi trials`` make of it."""

from __future__ import annotations

import asyncio
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from doubles import ListSink, default_cell, devices_for, plan_for

from sdi_hw.cli.insertion import RunOutcome
from sdi_hw.cli.run import EXIT_DONE, EXIT_FAILED, EXIT_UNVERIFIED, exit_code
from sdi_hw.cli.trials import summarise, table, trial_draw, trial_result, verdict_defect
from sdi_hw.config import load_scenario
from sdi_hw.executive.errors import ExecutiveError
from sdi_hw.executive.machine import Executive, RunSummary
from sdi_hw.executive.placed import (
    POCKET_TOL_MM,
    pocket_pose,
    pocket_verdict,
    retreat_bound_n,
    retreat_change_n,
    with_retreat,
)
from sdi_hw.executive.procedure import PHASES
from sdi_hw.geometry import TaskFrame, hole_pose_matrix, se3

FAST = {
    "speeds": {
        "travel_mm_s": 500,
        "approach_mm_s": 250,
        "search_mm_s": 50,
        "tilt_deg_s": 90,
        "regrasp_deg_s": 90,
        "tuck_deg_s": 90,
    }
}
RUN_TIMEOUT_S = 20.0
HOLE = hole_pose_matrix(TaskFrame.level((0.6, 0.0, 0.0), 0.3))


def shifted(t: np.ndarray, d_hole_mm: tuple[float, float, float]) -> np.ndarray:
    """``t`` moved by ``d_hole_mm`` along the hole frame's axes."""
    out = t.copy()
    out[:3, 3] += HOLE[:3, :3] @ (np.asarray(d_hole_mm) / 1e3)
    return out


# --- the camera's check --------------------------------------------------------------------


@pytest.mark.parametrize("name", ["card", "lid", "drycell", "vertical"])
def test_a_part_lying_in_its_pocket_is_confirmed(name: str) -> None:
    sc = load_scenario(name)
    v = pocket_verdict(sc, HOLE, pocket_pose(sc, HOLE, from_g_mm=0.5))
    assert v.confirmed, v
    assert v.measured["outside_mm"] <= 0.0 and v.measured["tilt_deg"] < 0.01


def test_a_part_knocked_onto_the_rim_is_not_confirmed() -> None:
    sc = load_scenario("card")
    on_rim = (0.0, (sc.hole.width_mm + sc.part.width_mm) / 2 + 5.0, sc.hole.depth_mm + 1.0)
    v = pocket_verdict(sc, HOLE, shifted(pocket_pose(sc, HOLE), on_rim))
    assert not v.confirmed
    assert v.reason.startswith("the part is not in its pocket") and v.measured["outside_mm"] > 40


def test_the_tolerance_is_a_bound_on_the_worst_corner() -> None:
    sc = load_scenario("card")
    inside = pocket_pose(sc, HOLE, from_g_mm=0.5)
    # Across: the part is narrower than the pocket; past the wall by less than the tolerance
    # it passes, by more it does not.
    room = (sc.hole.width_mm - sc.part.width_mm) / 2
    assert pocket_verdict(sc, HOLE, shifted(inside, (0, room + POCKET_TOL_MM - 0.2, 0))).confirmed
    far = pocket_verdict(sc, HOLE, shifted(inside, (0, room + POCKET_TOL_MM + 0.2, 0)))
    assert not far.confirmed and far.measured["outside_mm"] == pytest.approx(
        POCKET_TOL_MM + 0.2, abs=0.01
    )
    # Standing half out of the pocket (its upper end raised): outside, and tilted.
    raised = pocket_pose(sc, HOLE) @ se3(
        np.array([[np.cos(0.3), 0, np.sin(0.3)], [0, 1, 0], [-np.sin(0.3), 0, np.cos(0.3)]]),
        (0, 0, 0),
    )
    assert not pocket_verdict(sc, HOLE, raised).confirmed


def test_a_part_lying_tilted_in_the_pocket_is_not_confirmed() -> None:
    sc = load_scenario("lid")  # a deep pocket for its thickness: the tilt, not the walls
    a = np.radians(8.0)
    turn = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])
    lying = pocket_pose(sc, HOLE, from_g_mm=0.5)
    tilted = lying.copy()
    tilted[:3, :3] = lying[:3, :3] @ turn  # about the part's z: its length stays on the floor
    assert pocket_verdict(sc, HOLE, tilted).measured["tilt_deg"] < 0.01
    # About the part's y: one end up.
    b = np.radians(8.0)
    up = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    tilted[:3, :3] = lying[:3, :3] @ up
    v = pocket_verdict(sc, HOLE, tilted)
    assert not v.confirmed and v.measured["tilt_deg"] == pytest.approx(8.0, abs=0.01)


def test_an_unseen_tag_is_not_confirmed() -> None:
    sc = load_scenario("card")
    assert "part's tag" in pocket_verdict(sc, HOLE, None).reason
    assert "hole's tag" in pocket_verdict(sc, None, pocket_pose(sc, HOLE)).reason


# --- the retreat's wrench --------------------------------------------------------------------


def test_the_retreat_flags_the_part_coming_up_with_the_fingers() -> None:
    sc = load_scenario("card")
    rng = np.random.default_rng(1)
    held = np.array([1.0, -2.0, 11.0])
    start = rng.normal(0.0, 0.1, (10, 3)) + held
    same = rng.normal(0.0, 0.1, (10, 3)) + held
    weight = sc.part.mass_kg * 9.81
    loaded = same + np.array([0.0, 0.0, 3 * weight])  # a part three times the card's
    ok = pocket_verdict(sc, HOLE, pocket_pose(sc, HOLE, from_g_mm=0.5))
    change, noise = retreat_change_n(start, same)
    assert with_retreat(ok, change, retreat_bound_n(sc, noise)).confirmed
    change, noise = retreat_change_n(start, loaded)
    v = with_retreat(ok, change, retreat_bound_n(sc, noise))
    assert not v.confirmed and "came up with the fingers" in v.reason
    assert v.measured["retreat_force_change_n"] == pytest.approx(change, abs=1e-3)


def test_the_retreat_bound_grows_with_the_noise_not_into_false_alarms() -> None:
    sc = load_scenario("card")
    rng = np.random.default_rng(2)
    alarms = 0
    for _ in range(200):  # the trials' worst FT 300 noise: 3 x 0.1 N a sample
        a, b = rng.normal(0.0, 0.3, (10, 3)), rng.normal(0.0, 0.3, (10, 3))
        change, noise = retreat_change_n(a, b)
        alarms += change > retreat_bound_n(sc, noise)
    assert alarms == 0
    assert retreat_bound_n(sc, 0.0) == pytest.approx(max(0.5 * sc.part.mass_kg * 9.81, 0.2))


def test_the_retreat_needs_samples_at_both_ends() -> None:
    with pytest.raises(ValueError, match="two samples or more"):
        retreat_change_n([(0.0, 0.0, 0.0)], [(0.0, 0.0, 0.0), (0.0, 0.0, 0.0)])


# --- the executive on the doubles ---------------------------------------------------------------


async def run_doubles(name: str = "card", placed: Any = "pocket") -> tuple[Any, ListSink, Any]:
    sc = load_scenario(name, FAST)
    cell = default_cell(sc)
    if placed != "pocket":
        cell.placed_pose = placed(sc, cell.hole_pose) if callable(placed) else placed
    sink = ListSink(cell)
    ex = Executive(devices_for(cell), sc, plan_for(sc), sink=sink)
    try:
        async with asyncio.timeout(RUN_TIMEOUT_S):
            summary = await ex.run()
    finally:
        await ex.close()
    return summary, sink, ex


async def test_a_good_insertion_ends_done_after_the_last_look() -> None:
    summary, sink, _ = await run_doubles()
    assert summary.state == "done" and summary.success
    assert [m["to"] for m in sink.topic("/executive/state")][-3:] == ["release", "verify", "done"]
    assert summary.verdict is not None and summary.verdict["confirmed"]
    assert "retreat_force_change_n" in summary.verdict["measured"]
    assert PHASES[-1] == "verify" and "verify" in summary.phases_s
    looks = [m for m in sink.topic("/camera/sighting") if m["target"].startswith("placed_")]
    assert [m["target"] for m in looks] == ["placed_part", "placed_hole"]


async def test_the_lego_release_lifts_off_the_push_slides_press_before_its_first_sample() -> None:
    # The lego's push-slide ends 1 mm into the floor: sampled there, that press (1-19 N in
    # the Table I trials of session 11) read as the part coming up with the fingers. After the
    # release the open fingers are lifted off it, then sampled, then the rest of the retreat.
    from sdi_hw.executive.procedure import OPEN_CLEAR_MM

    summary, sink, ex = await run_doubles("lego")
    cell = sink.cell
    assert summary.state == "done", summary
    calls = [
        (d, c, a) for d, c, a in cell.calls if (d, c) in (("arm", "move_l"), ("gripper", "move"))
    ]
    opened = max(i for i, (d, _, _) in enumerate(calls) if d == "gripper")
    lift, rest = (np.asarray(a["pose"][:3]) for _, _, a in calls[opened + 1 : opened + 3])
    before = np.asarray(calls[opened - 1][2]["pose"][:3])  # the push-slide's end
    press = ex.options.push_press_mm
    assert np.linalg.norm(lift - before) * 1e3 == pytest.approx(press + OPEN_CLEAR_MM, abs=1e-6)
    total = np.linalg.norm(rest - before) * 1e3
    assert total == pytest.approx(ex.options.retreat_mm, abs=1e-6)  # the retreat as before


async def test_without_a_push_slide_the_release_lifts_the_open_fingers_first() -> None:
    # An opening finger may press on the floor or a lip (the lid, session 15: 17-34 N in 2 of
    # 20 trials, read as the part coming up): the open fingers go up OPEN_CLEAR_MM, are
    # sampled, then the rest of the retreat.
    from sdi_hw.executive.procedure import OPEN_CLEAR_MM

    _, sink, ex = await run_doubles("card")
    cell = sink.cell
    calls = [
        (d, c, a) for d, c, a in cell.calls if (d, c) in (("arm", "move_l"), ("gripper", "move"))
    ]
    opened = max(i for i, (d, _, _) in enumerate(calls) if d == "gripper")
    assert [(d, c) for d, c, _ in calls[opened + 1 :]] == [("arm", "move_l")] * 2
    lift, rest = (np.asarray(a["pose"][:3]) for _, _, a in calls[opened + 1 :])
    left = ex.options.retreat_mm - OPEN_CLEAR_MM
    assert np.linalg.norm(rest - lift) * 1e3 == pytest.approx(left, abs=1e-6)


def knocked(sc: Any, hole: np.ndarray) -> np.ndarray:
    out = pocket_pose(sc, hole).copy()
    out[:3, 3] += hole[:3, :3] @ np.array([0.0, 0.05, sc.hole.depth_mm / 1e3 + 0.001])
    return out


async def test_a_part_out_of_its_pocket_ends_unverified_not_done() -> None:
    summary, sink, ex = await run_doubles(placed=knocked)
    assert summary.state == "unverified" and not summary.success
    assert summary.stopped_in is None and summary.fault is None
    assert summary.verdict is not None and not summary.verdict["confirmed"]
    assert summary.verdict["reason"].startswith("the part is not in its pocket")
    assert summary.cycle_s is not None  # it ran to the end
    assert sink.topic("/executive/summary")[-1]["state"] == "unverified"
    # Not retried: the part was let go; the operator looks.
    with pytest.raises(ExecutiveError, match="only after an abort or a fault"):
        await ex.request_retry()


async def test_a_part_not_seen_at_the_last_look_ends_unverified() -> None:
    summary, _, _ = await run_doubles(placed=None)
    assert summary.state == "unverified"
    assert summary.verdict is not None and "part's tag" in summary.verdict["reason"]


# --- sdi run and sdi trials ----------------------------------------------------------------------


def summary_in(state: str, verdict: dict[str, Any] | None = None) -> RunSummary:
    return RunSummary(
        success=state == "done",
        state=state,
        stopped_in="tilt" if state == "fault" else None,
        fault={"kind": "X", "error": "y"} if state == "fault" else None,
        elapsed_s=1.0,
        cycle_s=None,
        regrasp_s=None,
        verdict=verdict,
    )


def outcome(state: str, inserted: bool, reason: str = "") -> RunOutcome:
    verdict = None if state == "fault" else {"confirmed": state == "done", "reason": reason}
    world = {"part_inserted": inserted, "part_dropped": not inserted}
    return RunOutcome(summary_in(state, verdict), Path("r.mcap"), None, {"world": world})


@pytest.mark.parametrize(
    ("state", "inserted", "code"),
    [
        ("done", True, EXIT_DONE),
        ("done", False, EXIT_FAILED),
        ("unverified", False, EXIT_UNVERIFIED),
        ("unverified", True, EXIT_UNVERIFIED),
        ("fault", False, EXIT_FAILED),
    ],
)
def test_sdi_run_exit_codes(state: str, inserted: bool, code: int) -> None:
    assert exit_code(outcome(state, inserted)) == code


def test_verdicts_compared() -> None:
    assert verdict_defect("done", True) is None
    assert verdict_defect("unverified", False) is None
    assert verdict_defect("fault", True) is None and verdict_defect("aborted", False) is None
    assert "not in its pocket" in (verdict_defect("done", False) or "")
    assert "lies in its pocket" in (verdict_defect("unverified", True) or "")


def test_trials_count_unverified_as_failures_and_report_defects() -> None:
    runs = [
        outcome("done", True),
        outcome("unverified", False, "the part is not in its pocket"),
        outcome("done", False),  # a defect: done with the part out
        outcome("unverified", True, "the last look did not see the part's tag"),  # a defect
        outcome("fault", False),
    ]
    trials = [trial_result(i, trial_draw(1, i), o) for i, o in enumerate(runs)]
    row = summarise("card", len(trials), 1, trials)
    assert row["successes"] == 1 and row["unverified"] == 2
    assert [d["trial"] for d in row["defects"]] == [3, 4]
    assert [f["trial"] for f in row["failures"]] == [2, 3, 4, 5]
    assert row["failures"][0]["why"] == "unverified: the part is not in its pocket"
    text = table([row])
    assert "verified end: 2 unverified, 2 defect(s)" in text
    assert "card trial 3: DEFECT: the executive ended done" in text


def test_a_trial_without_verdict_fields_still_reads() -> None:
    o = SimpleNamespace(
        to_json=lambda: {
            "success": False,
            "state": "aborted",
            "stopped_in": "tilt",
            "fault": None,
            "regrasp_s": None,
            "cycle_s": None,
            "record": "r",
        },
        sim=None,
    )
    t = trial_result(0, trial_draw(1, 0), o)
    assert t["defect"] is None and t["unverified"] is None and not t["world_inserted"]


# --- the service -------------------------------------------------------------------------------


def test_the_service_reports_an_unverified_run_as_an_ending_with_its_reason() -> None:
    from dataclasses import asdict

    from sdi_hw.service.service_run import ServiceRun
    from sdi_hw.service.view import outcome as outcome_text

    async def nothing() -> None:
        return None

    run = ServiceRun(
        "r1",
        SimpleNamespace(scenario=SimpleNamespace(name="card")),  # type: ignore[arg-type]
        Path("r.mcap"),
        Path("r.png"),
        on_change=lambda: None,
        full_rate=nothing,
        idle_rate=nothing,
    )
    s = summary_in("unverified", {"confirmed": False, "reason": "the part is not in its pocket"})
    run.write("/executive/summary", asdict(s))
    run.summary = s
    info = run.info()
    assert info.state == "unverified" and info.ended and info.success is False
    assert info.reason == "not confirmed in its pocket: the part is not in its pocket"
    assert outcome_text(info) == f"r1: unverified: {info.reason}"


# --- the hand camera's last look ---------------------------------------------------------------


class _Arm:
    def __init__(self) -> None:
        self.moves: list[list[float]] = []

    def tcp_pose(self) -> list[float]:
        return [0.3, 0.0, 0.2, 3.14159, 0.0, 0.0]

    async def move_l(self, pose: Any, speed_m_s: float, accel_m_s2: float) -> None:
        self.moves.append([float(v) for v in pose])


class _Locator:
    def __init__(self) -> None:
        self.frames: list[int] = []

    async def locate_placed(self, frames: int) -> tuple[str, str]:
        self.frames.append(frames)
        return "part", "hole"


async def test_the_last_look_goes_to_the_holes_view_and_stays() -> None:
    from sdi_hw.executive.hand_camera import PLACED_FRAMES, ViewingVision
    from sdi_hw.executive.options import ViewMotion

    view = [0.5, 0.1, 0.45, 3.14159, 0.0, 0.0]
    arm, loc = _Arm(), _Locator()
    vision = ViewingVision(arm, loc, np.eye(4), {"hole": view}, motion=ViewMotion(0.25, 0.8, 0.0))
    assert await vision.locate_placed() == ("part", "hole")
    assert len(arm.moves) == 1  # there, not back: the run is over
    np.testing.assert_allclose(arm.moves[0], view, atol=1e-6)
    assert loc.frames == [PLACED_FRAMES]
    # Without a view pose the camera looks from where the arm is.
    arm2 = _Arm()
    await ViewingVision(
        arm2, _Locator(), np.eye(4), {}, motion=ViewMotion(0.25, 0.8, 0.0)
    ).locate_placed()
    assert arm2.moves == []
