"""The expedited insertion's time savers: the contact search that crosses its free stretch
fast (``guarded_move(fast_mm=...)``, ``contact_g``), the FT 300's tare that stops averaging
once the mean is known, the vectorised stream resampling, the expedited preset's budget."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest
from doubles import (
    ArmDouble,
    DoubleCell,
    FTDouble,
    ListSink,
    default_cell,
    devices_for,
    plan_for,
)
from scipy.spatial.transform import Rotation, Slerp

from sdi_hw.config import load_scenario
from sdi_hw.config.robotiq import FT300Config
from sdi_hw.config.task import Guard
from sdi_hw.drivers.robotiq.ft300 import FT300, TARE_MIN_SAMPLES
from sdi_hw.errors import GuardNotTripped
from sdi_hw.executive.guarded import guarded_move
from sdi_hw.executive.machine import Executive
from sdi_hw.executive.options import CellOptions
from sdi_hw.executive.trajectory import knot_times, resample, to_ur
from sdi_hw.fakes.robotiq.ft300_fake import NOISE, FakeFT300
from sdi_hw.geometry import se3
from sdi_hw.planner import plan as plan_scenario

DOWN = se3(np.diag([1.0, -1.0, -1.0]), (0, 0, 0.5))
GUARD = Guard(threshold_n=2.0, samples=3, hysteresis_n=0.5)
RUN_TIMEOUT_S = 30.0


# --- resample ------------------------------------------------------------------------------


def _resample_per_pose(poses, progress, rate, dt):
    """The former per-pose loop, as the reference."""
    t_all = knot_times(progress, rate)
    total = float(t_all[-1])
    n = max(1, int(np.ceil(total / dt)))
    ts = np.linspace(0.0, total, n + 1)[1:]
    slerp = Slerp(t_all, Rotation.from_matrix(np.stack([m[:3, :3] for m in poses])))
    pos = np.stack([m[:3, 3] for m in poses])
    out = []
    for t, r in zip(ts, slerp(ts), strict=True):
        out.append([float(np.interp(t, t_all, pos[:, k])) for k in range(3)] + list(r.as_rotvec()))
    return ts, out


def test_resample_matches_the_per_pose_interpolation():
    rng = np.random.default_rng(3)
    progress = [90.0, 80.0, 65.0, 50.0, 31.0]
    poses = [
        se3(Rotation.from_rotvec(rng.normal(0, 0.4, 3)).as_matrix(), rng.normal(0, 0.1, 3))
        for _ in progress
    ]
    ts, out = resample(poses, progress, 45.0, 0.002)
    ts_ref, ref = _resample_per_pose(poses, progress, 45.0, 0.002)
    np.testing.assert_allclose(ts, ts_ref)
    np.testing.assert_allclose(np.array(out), np.array(ref), atol=1e-12)
    assert all(type(v) is float for v in out[0])  # plain floats for the drivers and JSON
    np.testing.assert_allclose(np.array(out[-1]), np.array(to_ur(poses[-1])), atol=1e-9)


def _tool_rates_deg_s(out: list[list[float]], dt: float) -> np.ndarray:
    rv = Rotation.from_rotvec(np.array(out)[:, 3:])
    return np.degrees((rv[1:] * rv[:-1].inv()).magnitude()) / dt


@pytest.mark.parametrize("total_deg", [60.0, 2.0])  # a trapezoid, and a triangle
def test_a_ramped_stream_starts_and_ends_at_rest(total_deg: float) -> None:
    """With a ramp the stream itself brings the tool to rest (its closing stop has nothing
    left to decelerate: STREAM_RAMP_S); the rate never passes the scenario's."""
    rate, ramp, dt = 45.0, 0.1, 0.002
    progress = np.linspace(90.0, 90.0 - total_deg, 31)
    poses = [
        se3(Rotation.from_euler("y", np.radians(p)).as_matrix(), (0, 0, 0.5)) for p in progress
    ]
    ts, out = resample(poses, progress, rate, dt, ramp)
    w = _tool_rates_deg_s(out, dt)
    assert w.max() <= rate * 1.001
    assert w[-1] < 0.02 * rate and w[0] < 0.05 * rate  # from rest, to rest
    np.testing.assert_allclose(np.array(out[-1]), np.array(to_ur(poses[-1])), atol=1e-9)
    knots = knot_times(progress, rate, ramp)
    assert knots[-1] == pytest.approx(ts[-1])
    assert np.all(np.diff(knots) > 0)
    if total_deg > rate * ramp:  # long enough to reach the rate: one ramp's time more
        assert ts[-1] == pytest.approx(total_deg / rate + ramp)
        assert w.max() == pytest.approx(rate, rel=1e-3)
    # Without a ramp: the flat rate from the first pose to the last (the former timing).
    _, flat = resample(poses, progress, rate, dt)
    assert _tool_rates_deg_s(flat, dt)[-1] > 0.9 * rate


# --- the two-stage guarded move --------------------------------------------------------------


def _arm(contacts: dict[int, float | None]):
    # Steps of 0.12 mm at 30 mm/s (rate 2 × the 2 ms sample period), a stiff contact.
    cell = DoubleCell(
        rate=2.0,
        stiffness_n_mm=20.0,
        contacts_mm={("idle", i): c for i, c in contacts.items()},
    )
    arm = ArmDouble(cell, to_ur(DOWN))
    return cell, arm, FTDouble(cell, arm)


async def _search(arm, ft, **kw):
    args = dict(
        name="down",
        guard=GUARD,
        move_dir_base=(0, 0, -1),
        measure_dir_base=None,
        speed_mm_s=10.0,
        max_travel_mm=18.0,
        accel_m_s2=1.0,
        r_tool_sensor=np.eye(3),
    )
    async with asyncio.timeout(RUN_TIMEOUT_S):
        return await guarded_move(arm, ft, **(args | kw))


def _moves(cell: DoubleCell) -> list[tuple[float, float]]:
    """(speed mm/s, max distance mm) of each move_until sent."""
    return [
        (a["speed_m_s"] * 1e3, a["max_distance_m"] * 1e3)
        for d, c, a in cell.calls
        if (d, c) == ("arm", "move_until")
    ]


async def test_the_free_stretch_goes_fast_then_the_search_goes_slow():
    # No contact within the fast 6 mm; the slow stage meets it 2 mm further on.
    cell, arm, ft = _arm({0: None, 1: 2.0})
    trip = await _search(arm, ft, fast_mm=6.0, fast_speed_mm_s=30.0)
    assert cell.commands() == ["tare", "move_until", "move_until"]
    (v1, d1), (v2, d2) = _moves(cell)
    assert (v1, d1) == pytest.approx((30.0, 6.0))
    # The slow stage may cover what is left of the 18 mm budget.
    assert v2 == pytest.approx(10.0) and d2 == pytest.approx(18.0 - 6.0, abs=0.2)
    assert trip.value_n >= GUARD.threshold_n
    assert 8.0 < trip.travelled_mm < 8.5


async def test_a_contact_in_the_fast_stretch_ends_the_search_there():
    cell, arm, ft = _arm({0: 3.0})
    trip = await _search(arm, ft, fast_mm=6.0, fast_speed_mm_s=30.0)
    assert cell.commands() == ["tare", "move_until"]
    assert _moves(cell) == [pytest.approx((30.0, 6.0))]
    assert 3.0 < trip.travelled_mm < 4.0


async def test_no_contact_in_either_stage_is_a_guard_not_tripped():
    cell, arm, ft = _arm({})
    with pytest.raises(GuardNotTripped, match="'down' never tripped"):
        await _search(arm, ft, fast_mm=6.0, fast_speed_mm_s=30.0, max_travel_mm=10.0)
    (_, d1), (_, d2) = _moves(cell)
    assert d1 == pytest.approx(6.0) and d2 == pytest.approx(4.0, abs=0.2)


async def test_no_fast_stage_unless_it_is_faster():
    cell, arm, ft = _arm({0: 5.0})
    await _search(arm, ft, fast_mm=6.0, fast_speed_mm_s=10.0)
    assert _moves(cell) == [pytest.approx((10.0, 18.0))]


# --- contact G of the expedited preset, on the doubles ------------------------------------------


async def _run(name: str):
    sc = load_scenario(name)
    cell = default_cell(sc)  # the contacts where expected: in each search's slow stage
    opt = CellOptions()
    cell.rate = 20.0
    sink = ListSink(cell)
    ex = Executive(devices_for(cell), sc, plan_for(sc), options=opt, sink=sink)
    try:
        async with asyncio.timeout(RUN_TIMEOUT_S):
            summary = await ex.run()
    finally:
        await ex.close()
    return sc, opt, cell, summary


@pytest.mark.parametrize("name", ["expedited", "card"])
async def test_the_searches_cross_their_free_stretches_fast(name):
    """Either profile: the edge search and contact G's two searches each go fast up to the
    margin before the contact the camera's sighting puts there, then at the search speed."""
    sc, opt, cell, summary = await _run(name)
    assert summary.success, summary.fault
    prof = opt.profile(sc)
    fast, slow, m = prof.search_fast_mm_s, sc.speeds.search_mm_s, prof.search_margin_mm
    moves = _moves(cell)
    assert [v for v, _ in moves] == pytest.approx([fast, slow] * 3)
    edge = opt.edge_clearance_mm
    assert moves[0][1] == pytest.approx(edge - m)
    # the rest of the search's reach (less what the fast stage overshot on the double)
    assert opt.edge_search_extra_mm < moves[1][1] <= opt.edge_search_extra_mm + m + 1e-9
    clear = sc.hole.depth_mm + prof.clearance_mm
    assert moves[2][1] == pytest.approx(clear - m)
    assert moves[4][1] == pytest.approx(prof.approach_offset_mm - m)
    # The release opens at the profile's speed.
    opens = [a for d, c, a in cell.calls if (d, c) == ("gripper", "move")]
    assert opens[-1]["speed_mm_s"] == pytest.approx(prof.release_mm_s)


async def test_a_profile_without_a_fast_speed_searches_in_one_stage():
    import dataclasses

    sc = load_scenario("card")
    opt = dataclasses.replace(CellOptions(), search_fast_mm_s=0.0)
    cell = default_cell(sc)
    cell.contacts_mm = {
        ("grasp", 0): opt.edge_clearance_mm,
        ("contact_g", 0): sc.hole.depth_mm + opt.clearance_mm,
        ("contact_g", 1): opt.approach_offset_mm,
    }
    cell.rate = 20.0
    ex = Executive(devices_for(cell), sc, plan_for(sc), options=opt, sink=ListSink(cell))
    try:
        async with asyncio.timeout(RUN_TIMEOUT_S):
            summary = await ex.run()
    finally:
        await ex.close()
    assert summary.success, summary.fault
    assert [v for v, _ in _moves(cell)] == pytest.approx([sc.speeds.search_mm_s] * 3)


# --- the expedited preset's budget --------------------------------------------------------------


def test_expedited_preset_leaves_room_for_the_sync_points():
    """The planned motion of the cycle (contact G → release) at the preset's speeds: the
    regrasp well under the paper's 2.5 s (five chunks, each ending in an arm/gripper sync, and
    a loaded host stretches a servo stream by up to ~10 %), the whole well under 7 s."""
    sc = load_scenario("expedited")
    p = plan_scenario(sc)
    opt = CellOptions()
    sp = sc.speeds

    def span(prim: str, key: str) -> float:
        vals = [getattr(w, key) for w in p.path if w.primitive == prim]
        return max(vals) - min(vals) if vals else 0.0

    regrasp = span("regrasp", "psi_deg") / sp.regrasp_deg_s
    assert regrasp <= 2.5 * 0.9
    clear = sc.hole.depth_mm + opt.expedited.clearance_mm
    along = opt.expedited.approach_offset_mm
    m = opt.expedited.search_margin_mm
    search = (clear - m + along - m) / opt.expedited.search_fast_mm_s + 2 * m / sp.search_mm_s
    motion = (
        search
        + (span("tilt", "theta_deg") + span("tilt2", "theta_deg")) / sp.tilt_deg_s
        + regrasp
        + span("tuck", "theta_deg") / sp.tuck_deg_s
    )
    assert motion <= 5.0, motion


# --- the FT 300's tare ----------------------------------------------------------------------------


async def _tare_count(noise_scale: float) -> tuple[int, np.ndarray, np.ndarray]:
    """(readings the default tare took, its bias, the fake's true offset)."""
    async with FakeFT300(noise=tuple(np.asarray(NOISE) * noise_scale)) as fake:
        cfg = FT300Config(port=fake.port, stale_after_s=0.5, reconnect_timeout_s=1.0)
        async with FT300(cfg) as sensor:
            await sensor.start_stream()
            seen: list[int] = []
            with sensor.subscribe() as sub:
                tare = asyncio.create_task(sensor.tare())
                async with asyncio.timeout(5.0):
                    while not tare.done():
                        s = await sub.get()
                        if not tare.done():
                            seen.append(s.seq)
                bias = np.asarray(await tare, float)
            truth = np.asarray(fake.world.wrist_wrench()) + fake.bias
            return len(seen), bias, truth


async def test_a_quiet_sensor_is_tared_in_the_minimum_count():
    n, bias, truth = await _tare_count(1.0)
    # (counted beside the tare's own subscription: ±2 readings)
    assert TARE_MIN_SAMPLES - 2 <= n <= 2 * TARE_MIN_SAMPLES
    assert np.allclose(bias[:3], truth[:3], atol=0.15)


async def test_a_noisy_sensor_averages_up_to_tare_samples():
    # 4 × the fake's noise: a 0.05 N standard error needs more than the 50 readings allowed.
    n, bias, truth = await _tare_count(4.0)
    assert n >= FT300Config().tare_samples - 2
    assert np.allclose(bias[:3], truth[:3], atol=0.25)
