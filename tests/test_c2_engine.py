"""The mission engine and the simulator, stepped deterministically (no wall clock)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import swarmsearch
from swarmsearch import SwarmSearchError, generators
from swarmsearch.c2.mission import MissionEngine, MissionStateError, UnknownUavError
from swarmsearch.c2.sim import SimFleet
from swarmsearch.c2.study import run_mission, run_study


def _mission(
    n_uavs: int = 3, budget: float = 8.0, variability: float = 0.15, seed: int = 0, **kw: object
) -> tuple[MissionEngine, SimFleet]:
    inst = generators.grid(
        6, 6, 600, 600, n_uavs=n_uavs, budget_min=budget, budget_max=budget, rng=seed
    )
    fleet = SimFleet(inst, variability=variability, seed=seed)
    engine = MissionEngine("m", inst, fleet, **kw)  # type: ignore[arg-type]
    engine.initial_plan()
    return engine, fleet


def _run(engine: MissionEngine, until: float = 1e9, dt: float = 1.0) -> None:
    while engine.active and engine.clock < until:
        engine.step(dt)


def _assert_everyone_gets_home(engine: MissionEngine) -> None:
    for t in engine.tracks:
        if t.status in ("flying", "holding"):
            assert t.route and t.route[-1] == engine.instance.source
            assert engine.route_time(t) <= t.available * (1 + 1e-9)
            assert not (set(t.route) - {engine.instance.source}) & set(engine.visited)


def test_sim_flies_at_speed_and_drains_per_bias():
    inst = swarmsearch.Instance([[0, 0], [100, 0]], source=0, speed=10.0, budgets=[100.0])
    fleet = SimFleet(inst, variability=0.0, noise=0.0)
    fleet.upload(0, [1, 0])
    (tel,) = fleet.advance(10.0)
    assert tel.reached == [1] and (tel.x, tel.y) == (100.0, 0.0)
    assert tel.battery == pytest.approx(0.9) and tel.mode == "mission"
    (tel,) = fleet.advance(15.0)
    assert tel.mode == "landed" and tel.battery == pytest.approx(0.8)
    windy = SimFleet(inst, variability=0.0, noise=0.0, wind=(-5.0, 0.0))
    windy.upload(0, [1, 0])
    (tel,) = windy.advance(10.0)  # 10 m/s over ground into a 5 m/s headwind: 15 m/s air
    assert tel.battery == pytest.approx(1 - 15.0 / 100.0)


def test_sim_runs_out_of_battery_on_the_way():
    inst = swarmsearch.Instance([[0, 0], [1000, 0]], source=0, speed=10.0, budgets=[50.0])
    fleet = SimFleet(inst, variability=0.0, noise=0.0)
    fleet.upload(0, [1, 0])
    (tel,) = fleet.advance(100.0)
    assert tel.mode == "depleted" and tel.x == pytest.approx(500.0) and fleet.depleted == [0]


def test_nominal_mission_completes_with_everyone_home():
    engine, fleet = _mission(seed=3)
    offline = swarmsearch.plan(engine.instance, "dp", reserve=0.1).coverage
    engine.start()
    visited: set[int] = set()
    version = engine.version
    while engine.active:
        engine.step(1.0)
        assert visited <= set(engine.visited)
        visited = set(engine.visited)
        if engine.version != version:
            version = engine.version
            _assert_everyone_gets_home(engine)
    assert engine.state == "completed" and not fleet.depleted
    assert all(t.status == "home" for t in engine.tracks)
    assert engine.coverage >= 0.85 * offline
    reasons = [p["reason"] for p in engine.take_outbox().plans]
    assert reasons[0] == "initial" and "periodic" in reasons


def test_engine_is_deterministic():
    runs = []
    for _ in range(2):
        engine, _ = _mission(seed=5)
        engine.start()
        _run(engine, until=60)
        engine.inject({"kind": "battery_drop", "uav": 0, "amount": 0.2})
        _run(engine)
        runs.append((engine.visited, engine.clock, engine.version))
    assert runs[0] == runs[1]


def test_lost_uav_nodes_are_reassigned():
    engine, fleet = _mission(n_uavs=3, budget=10.0, seed=1)
    engine.start()
    _run(engine, until=20)
    lost_route = [v for v in engine.tracks[1].route if v != engine.instance.source]
    assert lost_route
    engine.inject({"kind": "lost", "uav": 1})
    _run(engine, until=20 + engine.lost_after + 1.5)
    assert engine.tracks[1].status == "lost"
    others = {v for t in engine.tracks if t.uav != 1 for v in t.route}
    unvisited = set(lost_route) - set(engine.visited)
    assert unvisited and unvisited <= others | set(engine.visited)
    plans = engine.take_outbox().plans
    assert plans[-1]["reason"] == "UAV 2 lost" and "1" not in plans[-1]["routes"]
    _assert_everyone_gets_home(engine)
    _run(engine)
    assert engine.state == "completed" and not fleet.depleted


def test_battery_drop_triggers_replan_and_still_gets_home():
    engine, fleet = _mission(seed=2)
    engine.start()
    _run(engine, until=40)
    engine.inject({"kind": "battery_drop", "uav": 0, "amount": 0.3})
    engine.step(1.0)
    out = engine.take_outbox()
    assert "battery_drop" in [e["kind"] for e in out.events]
    assert "battery drop" in out.plans[-1]["reason"]
    _assert_everyone_gets_home(engine)
    _run(engine)
    assert not fleet.depleted


def test_battery_lower_than_model_is_noticed():
    engine, fleet = _mission(seed=4, variability=0.0, replan_every=1000.0)
    fleet.vehicles[0].bias = 1.25  # drains 25 % faster than the model
    engine.start()
    _run(engine, until=120)
    out = engine.take_outbox()
    assert any(e["kind"] == "battery_low" and e["uav"] == 0 for e in out.events)
    assert any("UAV 1 battery below model" in p["reason"] for p in out.plans)
    assert engine.tracks[0].rate > 1.1
    _run(engine)
    assert not fleet.depleted


def test_return_early_and_join():
    engine, fleet = _mission(seed=6)
    engine.start()
    _run(engine, until=30)
    engine.inject({"kind": "return_early", "uav": 2})
    engine.inject({"kind": "join", "budget": 400.0})
    engine.step(1.0)
    kinds = [e["kind"] for e in engine.take_outbox().events]
    assert "return_early" in kinds and "joined" in kinds
    assert engine.instance.n_uavs == 4 and engine.instance.budgets[3] == 400.0
    assert engine.tracks[2].status == "rtl" and engine.tracks[3].route
    _run(engine)
    assert engine.tracks[2].status == "home" and engine.tracks[3].status == "home"
    assert not fleet.depleted


def test_pause_holds_and_resume_replans():
    engine, _ = _mission(seed=7)
    engine.start()
    _run(engine, until=30)
    engine.pause()
    _run(engine, until=40)
    assert {t.status for t in engine.tracks} <= {"holding", "home", "idle"}
    xy = [(t.x, t.y) for t in engine.tracks]
    engine.step(1.0)
    assert xy == [(t.x, t.y) for t in engine.tracks]
    with pytest.raises(MissionStateError):
        engine.pause()
    engine.resume()
    assert engine.take_outbox().plans[-1]["reason"] == "resumed"
    _assert_everyone_gets_home(engine)


def test_long_pause_sends_uavs_home_before_the_reserve_is_gone():
    engine, fleet = _mission(seed=8, budget=4.0)
    engine.start()
    _run(engine, until=60)
    engine.pause()
    _run(engine, until=2000)
    assert all(t.status in ("home", "idle") for t in engine.tracks)
    assert not fleet.depleted


def test_rtl_one_all_and_abort():
    engine, fleet = _mission(seed=9)
    with pytest.raises(MissionStateError):
        engine.rtl(0)
    engine.start()
    _run(engine, until=20)
    with pytest.raises(UnknownUavError):
        engine.rtl(7)
    engine.rtl(1)
    assert engine.tracks[1].status == "rtl"
    assert engine.take_outbox().plans[-1]["reason"] == "UAV 2 returning to launch"
    engine.abort()
    assert engine.state == "aborted" and engine.active
    _run(engine)
    assert all(t.status == "home" for t in engine.tracks) and not fleet.depleted
    with pytest.raises(MissionStateError):
        engine.abort()


def test_bad_settings_and_faults_are_refused():
    inst = generators.grid(4, 4, 400, 400, rng=0)
    with pytest.raises(SwarmSearchError, match="choose from"):
        MissionEngine("m", inst, SimFleet(inst), planner="nope")
    engine = MissionEngine("m", inst, SimFleet(inst))
    with pytest.raises(SwarmSearchError, match="unknown fault"):
        engine.inject({"kind": "meteor"})
    with pytest.raises(UnknownUavError):
        engine.inject({"kind": "lost", "uav": 99})
    with pytest.raises(SwarmSearchError, match="amount"):
        engine.inject({"kind": "battery_drop", "uav": 0, "amount": 3})


def test_checkpoint_restore_continues_and_keeps_visited():
    engine, fleet = _mission(seed=10)
    engine.start()
    _run(engine, until=50)
    saved, visited = engine.checkpoint(), dict(engine.visited)
    inst = swarmsearch.Instance.from_dict(saved["instance"])
    again = MissionEngine("m", inst, SimFleet.restore(inst, saved["fleet"]))
    again.restore(saved, visited)
    again.replan("server restarted")
    _assert_everyone_gets_home(again)
    _run(again)
    assert set(visited) <= set(again.visited) and again.state == "completed"
    xy = [(v.x, v.y) for v in fleet.vehicles]
    assert len(xy) == len(again.tracks)


def test_study_mission_invariants():
    result = run_mission(11, faults=3)
    assert not result.invariant_violations and result.depleted == 0


def test_hundred_simulated_missions_with_faults(capsys):
    """The issue's evidence: 100 missions, random faults, ±15 % consumption, 10 % reserve."""
    figures = run_study(100, seed=0)
    with capsys.disabled():
        print(
            f"\n100 simulated missions: {figures['faults']} faults {figures['fault_kinds']}, "
            f"{figures['replans']} replans, UAVs run out of battery: {figures['depleted']} "
            f"(+{figures['unrecoverable_faults']} left unable to reach s by a battery drop), "
            f"coverage {figures['coverage_mean']:.1%} vs offline plan "
            f"{figures['offline_mean']:.1%} (ratio mean {figures['coverage_ratio_mean']:.2f})"
        )
    assert figures["depleted"] == 0
    assert figures["invariant_violations"] == []
    assert figures["coverage_ratio_mean"] > 0.7
    assert math.isfinite(figures["coverage_mean"])
    assert np.isclose(figures["missions"], 100)


def test_plans_across_an_exclusion_zone_raise_an_event():
    """Every plan version whose legs fly through a zone says so (and which legs) in an event."""
    from swarmsearch import geo
    from test_export import BAND
    from test_geo import geo_instance

    for zones, expected in ((BAND, True), (None, False)):
        inst = geo_instance(exclusions=zones, budgets=[1500.0, 1500.0])
        engine = MissionEngine("m", inst, SimFleet(inst, seed=0), planner="gb")
        engine.initial_plan()
        engine.start()
        _run(engine, until=60.0)
        engine.replan("operator")
        events = [e for e in engine.outbox.events if e["kind"] == "zone_crossing"]
        routes = {int(k): r for k, r in engine.outbox.plans[0]["routes"].items()}
        starts = {k: tuple(inst.coords[inst.starts[k]]) for k in routes}
        first = geo.crossings(inst, routes, starts)
        assert bool(first) == expected
        if expected:
            assert events[0]["message"].startswith(f"plan v1: {len(first)} leg(s)")
            assert any(e["message"].startswith(f"plan v{engine.version}:") for e in events)
        else:
            assert events == []
