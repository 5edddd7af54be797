"""The C2 simulator flies the instance's flight model; the engine estimates the wind.

Reference times come from a plain wind triangle written out here.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import swarmsearch
from swarmsearch import SwarmSearchError, generators
from swarmsearch.c2.mission import MissionEngine
from swarmsearch.c2.sim import SimFleet
from swarmsearch.c2.wind import WindEstimator, wind_from_air_data, wind_from_tracks


def ground_speed(airspeed: float, wind: tuple[float, float], u: np.ndarray) -> float:
    """Positive root g of |g u - w| = airspeed (u a unit vector)."""
    p = wind[0] * u[0] + wind[1] * u[1]
    return p + math.sqrt(p * p - (wind[0] ** 2 + wind[1] ** 2 - airspeed**2))


def tour_seconds(inst: swarmsearch.Instance, k: int, tour: list[int], wind) -> float:
    pts = inst.coords[tour]
    legs = 0.0
    for a, b in itertools.pairwise(pts):
        d = b - a
        length = math.hypot(*d)
        if length:
            legs += length / ground_speed(inst.speeds[k], wind, d / length)
    visits = sum(1 for p, q in itertools.pairwise(tour) if q != p and q != 0)
    return inst.takeoff_time[k] + legs + inst.waypoint_time * visits + inst.landing_time[k]


def windy_instance(wind=(3.0, -2.0)) -> swarmsearch.Instance:
    inst = generators.grid(5, 5, 500, 500, n_uavs=2, budget_min=6.0, budget_max=6.0, rng=1)
    return inst.replace(
        speeds=[8.0, 12.0],
        wind=list(wind),
        takeoff_time=[20.0, 12.0],
        landing_time=[15.0, 9.0],
        waypoint_time=2.0,
    )


def fly(fleet: SimFleet, uav: int, route: list[int], dt: float = 0.5) -> tuple[float, list[int]]:
    """Fly a route until landed; returns the seconds of flight and the nodes reached."""
    fleet.upload(uav, route)
    clock, reached = 0.0, []
    while fleet.vehicles[uav].mode not in ("landed", "depleted"):
        tel = fleet.advance(dt)[uav]
        clock += dt
        reached += tel.reached
        assert clock < 10_000
    return clock, reached


@pytest.mark.parametrize("k", [0, 1])
def test_sim_flies_the_planned_tour_time(k):
    inst = windy_instance()
    plan = swarmsearch.plan(inst, "gb")
    tour = list(plan.tours[k])
    assert len(set(tour)) > 3
    fleet = SimFleet(inst, variability=0.0, noise=0.0)
    clock, reached = fly(fleet, k, tour[1:], dt=0.25)
    used = (1 - fleet.vehicles[k].energy / fleet.vehicles[k].capacity) * inst.budgets[k]
    expected = tour_seconds(inst, k, tour, inst.wind)
    assert used == pytest.approx(expected, rel=1e-9)
    assert used == pytest.approx(plan.tour_times[k], rel=1e-9)
    assert clock == pytest.approx(expected, abs=0.25)  # landed within the step
    assert reached == [v for v in tour[1:] if v != inst.source]


def test_takeoff_climbs_at_the_source_and_landing_descends_there():
    inst = swarmsearch.Instance(
        [[0, 0], [100, 0]],
        source=0,
        speed=10.0,
        budgets=[100.0],
        takeoff_time=5.0,
        landing_time=4.0,
    )
    fleet = SimFleet(inst, variability=0.0, noise=0.0)
    fleet.upload(0, [1, 0])
    (tel,) = fleet.advance(5.0)
    assert (tel.x, tel.mode, tel.battery) == (0.0, "mission", pytest.approx(0.95))
    (tel,) = fleet.advance(20.0)  # out and back
    assert tel.reached == [1] and tel.x == pytest.approx(0.0) and tel.mode == "mission"
    (tel,) = fleet.advance(3.9)
    assert tel.mode == "mission"  # still descending
    (tel,) = fleet.advance(0.2)
    assert tel.mode == "landed" and tel.battery == pytest.approx(1 - 29.0 / 100)


def test_a_uav_in_flight_does_not_take_off_again():
    inst = swarmsearch.Instance(
        [[0, 0], [100, 0]], source=0, speed=10.0, budgets=[100.0], starts=[1], takeoff_time=30.0
    )
    fleet = SimFleet(inst, variability=0.0, noise=0.0)
    fleet.upload(0, [0])
    (tel,) = fleet.advance(5.0)
    assert tel.x == pytest.approx(50.0)


def test_each_uav_at_its_own_speed_and_the_true_wind():
    inst = swarmsearch.Instance(
        [[0, 0], [240, 0]], source=0, speed=10.0, budgets=[100.0, 100.0], speeds=[8.0, 12.0]
    )
    fleet = SimFleet(inst, variability=0.0, noise=0.0, wind=(4.0, 0.0))  # unknown to the plan
    for k in (0, 1):
        fleet.upload(k, [1, 0])
    tels = fleet.advance(10.0)
    assert [t.x for t in tels] == pytest.approx([120.0, 160.0])  # tail wind: 12, 16 m/s
    assert [t.airspeed for t in tels] == pytest.approx([8.0, 12.0])
    assert [t.heading for t in tels] == pytest.approx([90.0, 90.0])


def test_gusts_are_seeded_and_stay_flyable():
    inst = windy_instance()
    runs = []
    for _ in range(2):
        fleet = SimFleet(inst, variability=0.0, noise=0.0, gust=3.0, seed=4)
        fleet.upload(0, [6, 12, 0])
        runs.append([(t.x, t.y) for _ in range(30) for t in fleet.advance(1.0)[:1]])
    assert runs[0] == runs[1]
    calm_gusts = SimFleet(inst, variability=0.0, noise=0.0, gust=0.0)
    calm_gusts.upload(0, [6, 12, 0])
    assert runs[0] != [(t.x, t.y) for _ in range(30) for t in calm_gusts.advance(1.0)[:1]]


@pytest.mark.parametrize(
    "options",
    [{"wind": [9.0, 0.0]}, {"gust": -1.0}, {"gust": float("nan")}, {"wind": [1.0]}, {"x": 1}],
)
def test_sim_refuses_bad_options(options):
    with pytest.raises(SwarmSearchError):
        SimFleet.from_options(windy_instance(), options)


def test_snapshot_restores_mid_flight():
    inst = windy_instance()
    fleet = SimFleet(inst, variability=0.1, noise=0.02, gust=1.0, seed=3)
    fleet.upload(0, [6, 12, 0])
    fleet.upload(1, [3, 0])
    fleet.advance(7.0)
    copy = SimFleet.restore(inst, fleet.snapshot())
    for _ in range(40):
        a, b = fleet.advance(1.0), copy.advance(1.0)
        assert [(t.x, t.y, t.battery, t.mode) for t in a] == [
            (t.x, t.y, t.battery, t.mode) for t in b
        ]


# -- wind estimation -------------------------------------------------------------------------
def test_wind_from_air_data():
    # flying north at 10 m/s air, drifting east at 3 m/s: wind towards the east
    assert wind_from_air_data((3.0, 10.0), 10.0, 0.0) == pytest.approx((3.0, 0.0))


@pytest.mark.parametrize("wind", [(3.0, -2.0), (-5.0, 1.0), (0.0, 0.0), (0.5, 6.0)])
def test_wind_from_ground_speeds_along_legs(wind):
    gen = np.random.default_rng(0)
    angles = gen.uniform(0, 2 * math.pi, 12)
    u = np.column_stack([np.cos(angles), np.sin(angles)])
    v = gen.choice([8.0, 12.0], 12)
    s = np.array([ground_speed(a, wind, d) for a, d in zip(v, u, strict=True)])
    assert wind_from_tracks(u, s, v) == pytest.approx(wind, abs=1e-6)


def test_legs_in_one_direction_cannot_tell_the_wind():
    u = np.array([[1.0, 0.0], [1.0, 0.0], [-1.0, 0.0]])
    assert wind_from_tracks(u, np.array([12.0, 12.0, 8.0]), np.full(3, 10.0)) is None
    est = WindEstimator(min_tracks=2)
    est.add_track(0.0, (1.0, 0.0), 12.0, 10.0)
    est.add_track(1.0, (-1.0, 0.0), 8.0, 10.0)
    assert est.estimate() is None


def test_estimator_forgets_old_observations():
    est = WindEstimator(window=10.0, min_air=2)
    for clock in range(5):
        est.add_air(float(clock), (10.0, 0.0), 10.0, 90.0)  # calm
    for clock in range(20, 23):
        est.add_air(float(clock), (14.0, 0.0), 10.0, 90.0)  # 4 m/s tail wind
    assert est.estimate() == pytest.approx((4.0, 0.0))
    est.add_air(23.0, (float("nan"), 0.0), 10.0, 90.0)  # ignored
    assert est.estimate() == pytest.approx((4.0, 0.0))


def test_the_autopilots_own_wind_is_preferred_to_air_data_and_tracks():
    est = WindEstimator(min_air=2, min_tracks=2)
    for clock in range(3):
        est.add_air(float(clock), (14.0, 0.0), 10.0, 90.0)  # 4 m/s tail wind
        est.add_track(float(clock), (0.0, 1.0), 10.0, 10.0)
    assert est.estimate() == pytest.approx((4.0, 0.0))
    est.add_wind(3.0, (3.0, -1.0))
    assert est.estimate() == pytest.approx((4.0, 0.0))  # one is not yet min_air
    est.add_wind(4.0, (3.0, -1.0))
    est.add_wind(5.0, (float("inf"), 0.0))  # ignored
    assert est.estimate() == pytest.approx((3.0, -1.0))


@pytest.mark.parametrize("air_data", [True, False])
def test_engine_replans_when_the_wind_differs_from_the_plan(air_data):
    planned = windy_instance(wind=(0.0, 0.0))
    truth = (4.0, 2.0)
    fleet = SimFleet(planned, variability=0.0, noise=0.0, wind=truth, air_data=air_data)
    engine = MissionEngine("w", planned, fleet, planner="gb", replan_every=1e6)
    engine.initial_plan()
    engine.start()
    while engine.active and engine.instance.calm and engine.clock < 300:
        engine.step(1.0)
    assert engine.instance.wind == pytest.approx(truth, abs=0.3)
    out = engine.take_outbox()
    events = [e for e in out.events if e["kind"] == "wind"]
    assert len(events) == 1 and "from" in events[0]["message"]
    assert "wind changed" in out.plans[-1]["reason"]  # replanned at once, with the wind
    while engine.active:
        engine.step(1.0)
    assert not fleet.depleted


def test_engine_ignores_the_wind_when_told_to():
    planned = windy_instance(wind=(0.0, 0.0))
    fleet = SimFleet(planned, variability=0.0, noise=0.0, wind=(4.0, 2.0))
    engine = MissionEngine("w", planned, fleet, planner="gb", estimate_wind=False)
    engine.initial_plan()
    engine.start()
    for _ in range(120):
        engine.step(1.0)
    assert engine.instance.calm
    assert all(e["kind"] != "wind" for e in engine.take_outbox().events)


def test_a_uav_joining_a_mixed_fleet():
    inst = windy_instance()
    fleet = SimFleet(inst, variability=0.0, noise=0.0)
    engine = MissionEngine("j", inst, fleet, planner="gb")
    engine.initial_plan()
    engine.start()
    engine.step(1.0)
    engine.inject({"kind": "join", "budget": 300.0})
    engine.step(1.0)
    assert engine.instance.n_uavs == 3 and engine.instance.speeds[2] == inst.speed
    assert engine.instance.takeoff_time[2] == 20.0 and fleet.vehicles[2].takeoff_time == 20.0
    while engine.active:
        engine.step(1.0)
    assert not fleet.depleted


@pytest.mark.parametrize("seed", [1, 2, 5])
def test_missions_with_landing_time_finish_with_everyone_home(seed):
    """A UAV descending over the source still needs its landing time (it used to be 0,
    and a replan then found no UAV able to fly and failed)."""
    gen = np.random.default_rng(seed)
    inst = generators.grid(6, 6, 600, 600, n_uavs=3, budget_min=3, budget_max=5, rng=seed)
    inst = inst.replace(
        speeds=np.round(gen.uniform(9, 14, 3), 1).tolist(),
        wind=[float(gen.uniform(-5, 5)), float(gen.uniform(-5, 5))],
        takeoff_time=13.3,
        landing_time=20.0,
        waypoint_time=1.0,
    )
    fleet = SimFleet(inst, seed=seed, gust=0.5)
    engine = MissionEngine("l", inst, fleet, planner="dp")
    engine.initial_plan()
    engine.start()
    while engine.active:
        engine.step(1.0)
        assert engine.clock < 5000
    assert engine.state == "completed" and not fleet.depleted
    assert all(t.status in ("home", "idle") for t in engine.tracks)


def test_operator_sets_the_wind_and_the_mission_replans():
    inst = windy_instance(wind=(0.0, 0.0))
    fleet = SimFleet(inst, variability=0.0, noise=0.0)
    engine = MissionEngine("o", inst, fleet, planner="gb", estimate_wind=False)
    engine.initial_plan()
    engine.start()
    engine.step(1.0)
    engine.set_wind([3.0, 1.0])
    assert engine.instance.wind == (3.0, 1.0)
    out = engine.take_outbox()
    assert out.plans[-1]["reason"] == "wind set by the operator"
    assert any(e["kind"] == "wind" and "from 252 deg" in e["message"] for e in out.events)
    for bad in ([8.0, 0.0], [1.0], ["a", 1], [math.nan, 0.0], "3,1", [True, 0]):
        with pytest.raises(SwarmSearchError):
            engine.set_wind(bad)
    assert engine.instance.wind == (3.0, 1.0)
