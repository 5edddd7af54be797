"""The flight model: times checked against a plain re-statement of the wind triangle."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import swarmsearch
from swarmsearch import Instance, InvalidInstanceError, generators
from swarmsearch.flight import wind_from, wind_report


def reference_leg(a, b, airspeed, wind):
    """Seconds for a straight leg, solved from scratch: the air velocity (airspeed, heading
    chosen to hold the track) plus the wind must point along the leg."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    length = math.sqrt(dx * dx + dy * dy)
    if length == 0:
        return 0.0
    ux, uy = dx / length, dy / length
    wx, wy = wind
    # ground speed g: |g u - w| = v  =>  g^2 - 2 g (w.u) + |w|^2 - v^2 = 0, larger root
    p = wx * ux + wy * uy
    q = wx * wx + wy * wy - airspeed * airspeed
    g = p + math.sqrt(p * p - q)
    assert g > 0
    return length / g


def reference_tour(inst, k, tour):
    """Tour time as the instance docstring defines it, computed by hand."""
    if all(v == inst.source for v in tour):
        return 0.0
    legs = sum(
        reference_leg(inst.coords[i], inst.coords[j], inst.speeds[k], inst.wind)
        for i, j in itertools.pairwise(tour)
    )
    arrivals = sum(
        1 for p in range(1, len(tour)) if tour[p] != inst.source and tour[p] != tour[p - 1]
    )
    return inst.takeoff_time[k] + legs + inst.waypoint_time * arrivals + inst.landing_time[k]


SQUARE = [[0, 0], [400, 0], [400, 300], [0, 300], [200, 150]]


def test_tail_wind_leg_is_faster_than_the_head_wind_return():
    inst = Instance(SQUARE, source=0, speed=10.0, budgets=[1000.0], wind=(6.0, 0.0))
    out, back = inst.travel_time(0, 1), inst.travel_time(1, 0)
    assert out < 400 / 10 < back
    assert out == pytest.approx(400 / 16) and back == pytest.approx(400 / 4)
    # a cross wind slows both directions alike, by the crab angle
    north, south = inst.travel_time(1, 2), inst.travel_time(2, 1)
    assert north == pytest.approx(south) and north == pytest.approx(300 / 8)


@settings(max_examples=60, deadline=None)
@given(
    wind=st.tuples(st.floats(-5.5, 5.5), st.floats(-5.5, 5.5)),
    speeds=st.lists(st.floats(8, 20), min_size=2, max_size=2),
    takeoff=st.floats(0, 60),
    landing=st.floats(0, 60),
    waypoint=st.floats(0, 5),
    seed=st.integers(0, 10_000),
)
def test_every_time_matches_the_reference(wind, speeds, takeoff, landing, waypoint, seed):
    base = generators.random(12, 800, 600, n_uavs=2, rng=seed)
    inst = base.replace(
        speeds=speeds,
        wind=wind,
        takeoff_time=takeoff,
        landing_time=[landing, 2 * landing],
        waypoint_time=waypoint,
    )
    rng = np.random.default_rng(seed)
    for k in range(2):
        c = inst.cost_matrix(k)
        for _ in range(5):
            i, j = (int(v) for v in rng.integers(inst.n, size=2))
            ref = reference_leg(inst.coords[i], inst.coords[j], speeds[k], wind)
            assert inst.travel_time(i, j, k) == pytest.approx(ref, rel=1e-12, abs=1e-12)
            extra = waypoint if (i != j and j != inst.source) else 0.0
            assert c[i, j] == pytest.approx(ref + extra, rel=1e-12, abs=1e-12)
        tour = [inst.source, *rng.permutation(np.arange(1, inst.n))[:6].tolist(), inst.source]
        expected = reference_tour(inst, k, tour)
        assert inst.tour_time(k, tour) == pytest.approx(expected, rel=1e-12)
        # the planner's arc costs plus take-off and landing are the tour time
        arcs = sum(c[a, b] for a, b in itertools.pairwise(tour))
        assert arcs + takeoff + inst.landing_time[k] == pytest.approx(expected, rel=1e-12)


def test_a_round_trip_takes_longer_in_any_wind():
    inst = Instance(SQUARE, source=0, speed=10.0, budgets=[1000.0])
    calm = inst.path_time([0, 2, 0])
    for deg in range(0, 360, 30):
        windy = inst.replace(wind=wind_from(5.0, deg))
        assert windy.path_time([0, 2, 0]) > calm


def test_wind_from_is_meteorological():
    # a west wind (from 270 degrees) blows towards the east
    wx, wy = wind_from(4.0, 270.0)
    assert wx == pytest.approx(4.0) and wy == pytest.approx(0.0, abs=1e-12)
    assert wind_report((wx, wy)) == pytest.approx((4.0, 270.0))


def test_calm_instances_keep_the_old_times_bit_for_bit():
    inst = generators.grid(6, 7, 600, 700, n_uavs=2, rng=0)
    d = inst.coords[:, None, :] - inst.coords[None, :, :]
    old = np.hypot(d[..., 0], d[..., 1]) / inst.speed
    assert np.array_equal(inst.cost_matrix(), old)
    assert not inst.has_flight_model


def test_plan_that_fits_in_calm_air_is_infeasible_in_wind():
    calm = Instance(SQUARE, source=0, speed=10.0, budgets=[160.0])
    plan = swarmsearch.plan(calm, "gb")
    assert plan.is_feasible() and plan.coverage == 1.0
    windy = calm.replace(wind=(7.0, 0.0))
    again = swarmsearch.Plan(windy, plan.tours)
    assert not again.is_feasible()
    assert "over its budget" in again.violations()[0]
    # planning in the wind gives a plan that fits it
    replanned = swarmsearch.plan(windy, "gb")
    assert replanned.is_feasible() and replanned.coverage < 1.0


def test_takeoff_and_landing_come_off_the_budget():
    inst = Instance(SQUARE, source=0, speed=10.0, budgets=[150.0])
    full = swarmsearch.plan(inst, "gb")
    assert full.coverage == 1.0
    slow = inst.replace(takeoff_time=40.0, landing_time=30.0)
    plan = swarmsearch.plan(slow, "gb")
    assert plan.is_feasible()
    assert plan.coverage < 1.0
    k_time = plan.tour_times[0]
    assert k_time == pytest.approx(reference_tour(slow, 0, list(plan.tours[0])))
    assert k_time <= 150.0 + 1e-9


def test_a_uav_too_short_for_take_off_and_landing_stays_home():
    inst = Instance(
        SQUARE, source=0, speed=10.0, budgets=[60.0, 500.0], takeoff_time=40.0, landing_time=30.0
    )
    plan = swarmsearch.plan(inst, "dp")
    assert list(plan.tours[0]) == [0, 0] and plan.tour_times[0] == 0.0
    assert plan.is_feasible() and plan.coverage == 1.0


@pytest.mark.parametrize("method", ["gb", "dp", "p1", "p2", "p3"])
def test_planners_honour_mixed_speeds_and_wind(method):
    inst = generators.random(9, 600, 400, n_uavs=2, rng=3).replace(
        speeds=[6.0, 12.0],
        wind=(3.0, -2.0),
        waypoint_time=2.0,
        takeoff_time=10.0,
        budgets=[150.0, 150.0],
    )
    plan = swarmsearch.plan(inst, method, **({"time_limit": 30} if method[0] == "p" else {}))
    assert plan.is_feasible()
    for k, tour in enumerate(plan.tours):
        assert plan.tour_times[k] == pytest.approx(reference_tour(inst, k, list(tour)))
        assert plan.tour_times[k] <= inst.budgets[k] * (1 + 1e-9)


def test_exact_model_in_wind_matches_brute_force():
    """P1 with asymmetric costs: the optimum of the single tour equals brute force."""
    import itertools

    inst = generators.random(6, 500, 500, n_uavs=1, rng=7).replace(
        wind=(5.0, 1.0), waypoint_time=1.5, budgets=[10_000.0]
    )
    others = [v for v in range(inst.n) if v != inst.source]
    best = min(
        reference_tour(inst, 0, [inst.source, *perm, inst.source])
        for perm in itertools.permutations(others)
    )
    plan = swarmsearch.plan(inst, "p1", time_limit=60)
    assert plan.tour_times[0] == pytest.approx(best, rel=1e-6)


@pytest.mark.parametrize("method", ["cv-opt", "cv-ax"])
def test_christofides_refuses_wind_naming_the_planners_that_can(method):
    inst = generators.random(9, 600, 400, n_uavs=2, rng=3).replace(wind=(3.0, 0.0))
    with pytest.raises(swarmsearch.UnsupportedError, match="planners that can: gb, dp"):
        swarmsearch.plan(inst, method)


@pytest.mark.parametrize("method", ["cv-opt", "cv-ax"])
def test_christofides_honours_mixed_speeds_and_waypoint_time(method):
    inst = generators.random(20, 900, 700, n_uavs=2, rng=4).replace(
        speeds=[5.0, 15.0], waypoint_time=4.0, budgets=[200.0, 200.0]
    )
    plan = swarmsearch.plan(inst, method)
    assert plan.is_feasible()
    for k, tour in enumerate(plan.tours):
        assert plan.tour_times[k] == pytest.approx(reference_tour(inst, k, list(tour)))
    # the fast UAV covers more than the slow one
    assert len(plan.tours[1]) > len(plan.tours[0])


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"wind": [10.0, 0.0]}, "wind: 10 m/s is at or above the airspeed of UAV 1"),
        ({"wind": [3.0, 4.0], "speeds": [12.0, 5.0]}, "at or above the airspeed of UAV 2"),
        ({"wind": [1.0]}, "wind: must be a pair"),
        ({"wind": [float("nan"), 0.0]}, "wind\\[0\\]: must be finite"),
        ({"speeds": [10.0]}, "speeds: has 1 entries but there are 2 UAVs"),
        ({"speeds": [10.0, -1.0]}, "speeds\\[1\\]: must be positive"),
        ({"speeds": [10.0, float("inf")]}, "speeds\\[1\\]: must be finite"),
        ({"speeds": 10.0}, "speeds: must be a list"),
        ({"takeoff_time": -1.0}, "takeoff_time: must not be negative"),
        ({"landing_time": [1.0, float("nan")]}, "landing_time\\[1\\]: must be finite"),
        ({"landing_time": [1.0, 2.0, 3.0]}, "landing_time: has 3 entries"),
        ({"waypoint_time": -0.5}, "waypoint_time: must not be negative"),
        ({"waypoint_time": 1e12}, "waypoint_time: 1e\\+12 s is above the limit"),
        ({"speed": 1e9}, "speed: 1e\\+09 m/s is above the limit"),
    ],
)
def test_bad_flight_model_fields_are_refused_by_name(changes, message):
    data = {"nodes": SQUARE, "source": 0, "speed": 10.0, "budgets": [100.0, 100.0], **changes}
    with pytest.raises(InvalidInstanceError, match=message):
        Instance.from_dict(data)


def test_flight_model_round_trips_through_json_and_changes_the_digest():
    base = Instance(SQUARE, source=0, speed=10.0, budgets=[100.0, 120.0])
    inst = base.replace(
        speeds=[8.0, 12.0],
        wind=(2.0, -1.0),
        takeoff_time=[20.0, 25.0],
        landing_time=15.0,
        waypoint_time=1.0,
    )
    again = Instance.from_dict(inst.to_dict())
    assert again.digest == inst.digest != base.digest
    assert again.speeds == (8.0, 12.0) and again.wind == (2.0, -1.0)
    assert again.takeoff_time == (20.0, 25.0) and again.landing_time == (15.0, 15.0)
    # today's files are unchanged: no new keys without the new fields
    assert set(base.to_dict()) == {"nodes", "source", "speed", "budgets"}


def test_frame_meta_and_info_are_deep_frozen():
    meta = {"generator": {"rows": [1, 2]}}
    inst = Instance(SQUARE, source=0, speed=10.0, budgets=[100.0], meta=meta)
    digest = inst.digest
    meta["generator"]["rows"].append(3)
    assert inst.meta["generator"]["rows"] == (1, 2) and inst.digest == digest
    with pytest.raises(TypeError):
        inst.meta["generator"]["x"] = 1  # type: ignore[index]
    plan = swarmsearch.plan(inst, "gb")
    with pytest.raises(TypeError):
        plan.info["x"] = 1  # type: ignore[index]
    with pytest.raises(ValueError):
        plan.tour_times[0] = 0.0


def test_residual_instance_keeps_the_model_and_drops_takeoff_for_airborne_uavs():
    from swarmsearch.replan import residual_instance

    inst = Instance(
        SQUARE,
        source=0,
        speed=10.0,
        budgets=[300.0, 300.0],
        speeds=[8.0, 12.0],
        wind=(2.0, 1.0),
        takeoff_time=30.0,
        landing_time=20.0,
        waypoint_time=2.0,
    )
    res = residual_instance(
        inst, [1], [(100.0, 50.0), (0.0, 0.0)], [200.0, 250.0], airborne=[True, False]
    )
    r = res.instance
    assert r.speeds == (8.0, 12.0) and r.wind == (2.0, 1.0) and r.waypoint_time == 2.0
    assert r.takeoff_time == (0.0, 30.0) and r.landing_time == (20.0, 20.0)
    # an estimated wind replaces the planned one
    again = residual_instance(inst, [1], [(100.0, 50.0), None], [200.0, 0.0], wind=(-3.0, 0.0))
    assert again.instance.wind == (-3.0, 0.0) and again.uavs == (0,)


@pytest.mark.parametrize("method", ["gb", "dp", "swarm", "cv-opt"])
def test_a_uav_that_cannot_pay_for_takeoff_and_landing_is_grounded(method):
    """Found by the swarm helper: with arcs of zero cost (nodes at one place) a budget of
    0 after take-off and landing still let a planner send the UAV out."""
    inst = Instance(
        [[0, 0], [0, 0], [50, 0]], source=0, speed=1.0, budgets=[1.0, 200.0], takeoff_time=2.0
    )
    plan = swarmsearch.plan(inst, method)
    assert plan.is_feasible(), plan.violations()
    assert list(plan.tours[0]) == [0, 0] and plan.info["grounded"] == (1,)
    assert plan.coverage == 1.0
    alone = swarmsearch.plan(inst.replace(budgets=[1.0]), method)
    assert alone.tours == ((0, 0),) and alone.is_feasible()


def test_frozen_instances_and_plans_survive_pickle():
    """Process pools (the C2's replans, Dask) pickle instances and plans: frozen mappings
    must come back equal and still frozen."""
    import pickle

    inst = Instance(SQUARE, source=0, speed=10.0, budgets=[100.0], meta={"a": {"b": [1, 2]}})
    plan = swarmsearch.plan(inst, "gb")
    again = pickle.loads(pickle.dumps(plan))
    assert again.instance.meta == {"a": {"b": (1, 2)}} and again.instance.digest == inst.digest
    assert again.tours == plan.tours
    with pytest.raises(TypeError):
        again.instance.meta["c"] = 1  # type: ignore[index]
