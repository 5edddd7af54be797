"""The mission engine and the simulator, stepped deterministically (no wall clock)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import swarmsearch
from swarmsearch import SwarmSearchError, generators
from swarmsearch.c2.mission import MissionEngine, MissionStateError, UnknownUavError
from swarmsearch.c2.sim import SimFleet
from swarmsearch.c2.study import run_mission, run_study
from swarmsearch.vehicles.protocol import Notice, Telemetry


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


# -- an oracle written from the problem statement, not from the engine ------------------------
def oracle_time(inst: swarmsearch.Instance, x: float, y: float, route: list[int]) -> float:
    """Seconds to fly straight from ``(x, y)`` through ``route`` (then home) at the speed.

    An empty route means straight home. Plain Python (``math.dist``), so that a slip in
    the engine's own figures (say, the leg from the UAV to its first node left out)
    cannot hide in the check.
    """
    sx, sy = (float(c) for c in inst.coords[inst.source])
    points = [(x, y), *((float(inst.coords[v][0]), float(inst.coords[v][1])) for v in route)]
    if points[-1] != (sx, sy) or len(points) == 1:
        points.append((sx, sy))
    return math.fsum(math.dist(a, b) for a, b in itertools.pairwise(points)) / inst.speed


def true_flight_left(fleet: SimFleet, uav: int) -> float:
    """The simulator's ground truth: energy left at the UAV's own consumption rate."""
    v = fleet.vehicles[uav]
    return max(v.energy, 0.0) / v.bias


def _assert_everyone_gets_home(engine: MissionEngine, fleet: SimFleet) -> None:
    """Right after a plan: every UAV in the air can fly its route home, per the oracle."""
    inst = engine.instance
    for t in engine.tracks:
        if t.status in ("flying", "holding"):
            v = fleet.vehicles[t.uav]
            assert t.route and t.route[-1] == inst.source
            need = oracle_time(inst, v.x, v.y, t.route)
            assert need <= t.available * (1 + 1e-9), (t.uav, need, t.available)
            assert not (set(t.route) - {inst.source}) & set(engine.visited)


@pytest.mark.parametrize("seed", [0, 3, 9])
def test_engine_flight_times_agree_with_the_oracle_at_every_step(seed: int) -> None:
    """What the engine decides on (route and home times, flight left) checked step by step.

    Faults included: a battery drop, a UAV sent home, and a pause.
    """
    engine, fleet = _mission(seed=seed)
    inst = engine.instance
    engine.start()
    checked = 0
    while engine.active:
        engine.step(1.0)
        if engine.clock == 40:
            engine.inject({"kind": "battery_drop", "uav": 0, "amount": 0.2})
        if engine.clock == 70:
            engine.rtl(1)
        if engine.clock == 90 and engine.state == "running":
            engine.pause()
        if engine.clock == 110 and engine.state == "paused":
            engine.resume()
        for t in engine.tracks:
            if t.status not in ("flying", "holding", "rtl"):
                continue
            v = fleet.vehicles[t.uav]
            assert (t.x, t.y) == (v.x, v.y)  # the engine knows where the UAV is
            want = oracle_time(inst, v.x, v.y, t.route)
            assert engine.route_time(t) == pytest.approx(want, rel=1e-9, abs=1e-9)
            assert engine.home_time(t) == pytest.approx(oracle_time(inst, v.x, v.y, []), rel=1e-9)
            if t.status == "flying":  # the margin check keeps every route home affordable
                assert want <= t.available * (1 + 1e-9), (engine.clock, t.uav, want, t.available)
            checked += 1
    assert checked > 100 and not fleet.depleted


@pytest.mark.parametrize("seed", range(4))
def test_flight_left_converges_to_the_simulated_truth(seed: int) -> None:
    """``flight_left`` (battery / estimated rate) against the simulator's own drain rate."""
    engine, fleet = _mission(seed=seed)
    engine.start()
    worst = 0.0
    while engine.active:
        engine.step(1.0)
        for msg, t in zip(engine.state_message()["uavs"], engine.tracks, strict=True):
            if t.status == "flying" and t.airtime >= 60:
                truth = true_flight_left(fleet, t.uav)
                worst = max(worst, abs(msg["flight_left"] - truth) / t.capacity)
    biases = [v.bias for v in fleet.vehicles]
    assert max(abs(b - 1) for b in biases) > 0.05  # the estimate had something to learn
    assert worst <= 0.05


class ScriptedFleet:
    """A fleet that reports what the test says and records the commands (engine unit tests)."""

    kind = "scripted"

    def __init__(self) -> None:
        self.next: list[Telemetry] = []
        self.uploads: list[tuple[int, list[int]]] = []
        self.rtls: list[int] = []

    def upload(self, uav: int, route: list[int]) -> None:
        self.uploads.append((uav, list(route)))

    def hold(self, uav: int) -> None:
        pass

    def rtl(self, uav: int) -> None:
        self.rtls.append(uav)

    def advance(self, dt: float) -> list[Telemetry]:
        out, self.next = self.next, []
        return out

    def inject(self, fault: object) -> dict[str, object]:
        raise NotImplementedError

    def snapshot(self) -> dict[str, object]:
        return {}

    def now(self) -> None:
        return None  # scripted time: the engine steps it

    def close(self) -> None:
        pass


@pytest.mark.parametrize("fits", [False, True])
def test_margin_counts_the_leg_from_the_uav_to_its_next_node(fits: bool) -> None:
    """A UAV half-way along a long first leg: its route fits its battery only without that leg.

    The engine must see that the route no longer fits (and replan), and must not replan
    when it does fit, the leg counted once.
    """
    inst = swarmsearch.Instance(
        [[0, 0], [1000, 0], [1000, 100]], source=0, speed=10.0, budgets=[400.0]
    )
    fleet = ScriptedFleet()
    engine = MissionEngine("m", inst, fleet, planner="gb", replan_every=1e6)  # type: ignore[arg-type]
    engine.initial_plan()
    engine.start()
    route = list(engine.tracks[0].route)
    assert route == [1, 2, 0] and fleet.uploads == [(0, route)]
    x, y = 500.0, 0.0  # half-way to node 1
    need = oracle_time(inst, x, y, route)  # 50 + 10 + 100.5 s
    without_leg = oracle_time(inst, *inst.coords[route[0]], route[1:])  # 110.5 s
    reserve_half = 1 - engine.reserve / 2
    # the battery left: either between "fits without the leg" and "fits with it", or ample
    left = need / reserve_half + 20 if fits else (without_leg / reserve_half + need) / 2
    assert fits or without_leg / reserve_half < left < need
    fleet.next = [Telemetry(0, x, y, left / 400.0, 400.0, "mission")]
    engine.step(1.0)
    reasons = [p["reason"] for p in engine.take_outbox().plans]
    if fits:
        assert reasons == ["initial"] and engine.tracks[0].route == route
        return
    assert reasons == ["initial", "battery margin"]
    t = engine.tracks[0]
    new = [r for u, r in fleet.uploads[1:] if u == 0]
    assert fleet.rtls == [0] or (new and new[-1] == t.route)
    assert oracle_time(inst, x, y, t.route) <= t.available * (1 - engine.reserve) + 1e-9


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
    (tel,) = windy.advance(10.0)  # 10 m/s of air into a 5 m/s headwind: 5 m/s over ground
    assert (tel.x, tel.y) == pytest.approx((50.0, 0.0)) and tel.battery == pytest.approx(0.9)
    assert tel.velocity == pytest.approx((5.0, 0.0))
    assert (tel.airspeed, tel.heading) == pytest.approx((10.0, 90.0))
    (tel,) = windy.advance(10.0)  # and 15 m/s over ground on the way back
    assert tel.reached == [1] and tel.x == pytest.approx(100.0)
    (tel,) = windy.advance(100.0 / 15.0)
    assert tel.mode == "landed" and tel.battery == pytest.approx(1 - (20 + 100 / 15) / 100)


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
            _assert_everyone_gets_home(engine, fleet)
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


def test_each_uav_reports_the_age_of_its_last_fresh_telemetry(monkeypatch):
    """The state says how long ago each vehicle last reported (wall seconds), so the page
    shows that age rather than guessing from values that have not changed."""
    import swarmsearch.c2.mission as mission

    wall = [1000.0]
    monkeypatch.setattr(mission.time, "time", lambda: wall[0])
    engine, _ = _mission(n_uavs=2, budget=10.0, seed=1)
    assert [u["telemetry_age"] for u in engine.state_message()["uavs"]] == [None, None]
    engine.start()
    engine.step(1.0)
    assert [u["telemetry_age"] for u in engine.state_message()["uavs"]] == [0.0, 0.0]
    engine.inject({"kind": "lost", "uav": 1})  # it goes silent
    for _ in range(5):
        wall[0] += 2.0
        engine.step(1.0)
    ages = [u["telemetry_age"] for u in engine.state_message()["uavs"]]
    assert ages[0] == 0.0 and ages[1] >= 8.0, ages
    wall[0] += 1.5  # no step: the age still grows
    assert engine.state_message()["uavs"][1]["telemetry_age"] == ages[1] + 1.5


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
    _assert_everyone_gets_home(engine, fleet)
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
    _assert_everyone_gets_home(engine, fleet)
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
    engine, fleet = _mission(seed=7)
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
    _assert_everyone_gets_home(engine, fleet)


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
    restored = SimFleet.restore(inst, saved["fleet"])
    again = MissionEngine("m", inst, restored)
    again.restore(saved, visited)
    again.replan("server restarted")
    _assert_everyone_gets_home(again, restored)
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
    from test_export import straight_legs
    from test_geo import geo_instance

    # An instance whose legs fly straight across a zone (no airspace: made before
    # routing existed; a routed instance never crosses, see tests/test_airspace.py).
    for crossing, expected in ((True, True), (False, False)):
        budgets = [1500.0, 1500.0]
        inst = straight_legs(budgets) if crossing else geo_instance(budgets=budgets)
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


# -- unknown is unknown: stale telemetry, real-time clock (issue 18) ----------------------------
class _BlindFleet(SimFleet):
    """A simulator whose UAVs in ``blind`` report heartbeats without position or battery,
    those in ``silent`` nothing, and whose wall clock (``wall``: a real-time fleet) the
    test sets."""

    def __init__(self, *args: object, **kw: object) -> None:
        super().__init__(*args, **kw)  # type: ignore[arg-type]
        self.blind: set[int] = set()
        self.silent: set[int] = set()  # not reported at all
        self.wall: float | None = None

    def advance(self, dt: float) -> list[Telemetry]:
        out = [t for t in super().advance(dt) if t.uav not in self.silent]
        for tel in out:
            if tel.uav in self.blind:
                tel.x = tel.y = tel.battery = None
                tel.reached = []
        return out

    def now(self) -> float | None:
        return self.wall


def test_a_stale_uav_is_not_planned_from_a_guess():
    inst = generators.grid(6, 6, 600, 600, n_uavs=2, budget_min=8, budget_max=8, rng=1)
    fleet = _BlindFleet(inst, variability=0.0, noise=0.0)
    engine = MissionEngine("m", inst, fleet, replan_every=5.0)
    engine.initial_plan()
    engine.start()
    _run(engine, until=20)
    fleet.blind = {1}
    engine.step(1.0)
    t = engine.tracks[1]
    where, battery = (t.x, t.y), t.battery
    assert t.stale and engine.state_message()["uavs"][1]["stale"] is True
    assert "stale" in [e["kind"] for e in engine.outbox.events]
    _run(engine, until=40)  # periodic replans happen meanwhile
    versions = [p for p in engine.outbox.plans if p["clock"] > 20]
    assert versions, "the fresh UAV must still be replanned"
    assert all("1" not in p["routes"] for p in versions)  # the stale one is not planned
    assert (t.x, t.y) == where and t.battery == battery  # nothing made up meanwhile
    assert all(s["uav"] != 1 for s in engine.outbox.telemetry if s["clock"] > 21)
    fleet.blind = set()
    engine.step(1.0)
    assert not t.stale and "UAV 2 reports again" in engine.outbox.plans[-1]["reason"]


def test_everyone_stale_defers_the_replan_until_they_report():
    inst = generators.grid(5, 5, 400, 400, n_uavs=2, budget_min=8, budget_max=8, rng=2)
    fleet = _BlindFleet(inst, variability=0.0, noise=0.0)
    engine = MissionEngine("m", inst, fleet)
    engine.initial_plan()
    engine.start()
    _run(engine, until=10)
    fleet.blind = {0, 1}
    engine.step(1.0)
    before = engine.version
    engine.replan("server restarted")
    assert engine.version == before  # no plan from guessed positions
    fleet.blind = set()
    engine.step(1.0)
    assert engine.version == before + 1
    assert engine.outbox.plans[-1]["reason"].startswith("server restarted")


def test_a_real_time_clock_follows_the_fleet_across_a_restart():
    inst = generators.grid(5, 5, 400, 400, n_uavs=1, budget_min=8, budget_max=8, rng=3)
    fleet = _BlindFleet(inst, variability=0.0, noise=0.0)
    fleet.wall = 1000.0
    engine = MissionEngine("m", inst, fleet)
    engine.initial_plan()
    engine.start()
    engine.step(0.1)
    for wall in (1001.0, 1002.5, 1004.0):
        fleet.wall = wall
        engine.step(0.1)  # the 0.1 s asked for does not count: the wall clock does
    assert engine.clock == pytest.approx(4.1)
    saved, visited = engine.checkpoint(), dict(engine.visited)
    again_fleet = _BlindFleet(inst, variability=0.0, noise=0.0)
    again_fleet.wall = 1010.0  # a 6 s outage, longer than lost_after
    again_fleet.silent = {0}  # not heard from yet
    again = MissionEngine("m", inst, again_fleet, lost_after=2.0)
    again.restore(saved, visited)
    assert all(t.stale for t in again.tracks if t.status == "flying")
    again.step(0.1)
    assert again.clock == pytest.approx(10.1)
    assert again.tracks[0].status == "flying"  # the server was away, not the UAV


def test_the_routes_own_return_is_not_an_early_return():
    inst = generators.grid(4, 4, 300, 300, n_uavs=1, budget_min=8, budget_max=8, rng=4)
    fleet = SimFleet(inst, variability=0.0, noise=0.0)
    engine = MissionEngine("m", inst, fleet)
    engine.initial_plan()
    engine.start()
    t = engine.tracks[0]
    while engine.active and [v for v in t.route if v != inst.source]:
        engine.step(1.0)
    tel = Telemetry(0, t.x, t.y, t.battery, t.capacity, "rtl")
    engine._absorb(t, tel, 1.0)  # the vehicle flies its mission's final RTL item
    kinds = [e["kind"] for e in engine.outbox.events]
    assert t.status == "rtl" and "return_early" not in kinds


def test_a_refused_start_pauses_instead_of_completing():
    inst = generators.grid(4, 4, 300, 300, n_uavs=1, budget_min=8, budget_max=8, rng=5)

    class Refusing(SimFleet):
        def upload(self, uav: int, route: list[int]) -> None:
            self.refusal = True

        def advance(self, dt: float) -> list[Telemetry]:
            out = super().advance(dt)
            if getattr(self, "refusal", False):
                self.refusal = False
                out[0].notices = [Notice("refused", "UAV 1: mission start failed: no")]
            return out

    engine = MissionEngine("m", inst, Refusing(inst))
    engine.initial_plan()
    engine.start()
    engine.step(1.0)
    assert engine.state == "paused" and engine.active  # not "completed", fleet kept
    assert "start_refused" in [e["kind"] for e in engine.outbox.events]
    engine.resume()  # tries again
    assert engine.state == "running"


def test_a_return_home_is_drawn_round_a_zone_only_when_the_fleet_flies_it_so():
    """The state's via-points of an RTL leg: the simulator routes it round the zone; a
    real autopilot's RTL flies straight home, so none are claimed for it."""
    from c2support import AREA, ZONE
    from swarmsearch import geo
    from swarmsearch.c2.service import lonlat_of

    inst = geo.area_instance(
        geo.parse_area(AREA),
        (47.3688, 8.5388),
        [1500.0],
        spacing=90.0,
        exclusions=geo.parse_area(ZONE),
    )
    s = inst.coords[inst.source]
    far = next(v for v in range(inst.n) if len(inst.leg_route(inst.coords[v], s)))
    vias = inst.leg_route(inst.coords[far], s)
    for kind, drawn in (("sim", len(vias)), ("mavlink", 0)):
        fleet = SimFleet(inst)
        fleet.kind = kind
        engine = MissionEngine("m", inst, fleet, planner="gb")
        engine.lonlat = lonlat_of(inst)
        t = engine.tracks[0]
        t.x, t.y = (float(c) for c in inst.coords[far])
        t.status, t.route = "rtl", []
        got = engine.state_message()["uavs"][0]["vias"]
        assert sum(len(v) for v in got.values()) == drawn, (kind, got)
        assert set(got) <= {"0"}


def test_each_route_left_is_the_rest_of_the_plan_it_names():
    """``route_plan`` names the plan whose route a UAV's remaining route ends: a page that
    drew the newest plan it had before the next one loaded drew legs not flown (and via-
    points of other legs: a route across a no-fly zone, seen on the page under load)."""
    engine, _ = _mission(n_uavs=3, budget=10.0, seed=1)
    plans: dict[int, dict] = {}
    engine.start()
    lost_at = None
    while engine.state == "running" and engine.clock < 200:
        engine.step(1.0)
        plans |= {p["version"]: p for p in engine.take_outbox().plans}
        if lost_at is None and engine.clock >= 20:
            engine.inject({"kind": "lost", "uav": 1})
            lost_at = engine.clock
        for t, u in zip(engine.tracks, engine.state_message()["uavs"]):
            if not t.route:
                continue
            plan = plans[u["route_plan"]]
            planned = plan["routes"][str(t.uav)]
            assert (
                u["route_left"] == len(t.route)
                and planned[len(planned) - len(t.route) :] == t.route
            )
            assert planned[len(planned) - u["route_left"]] == u["next"]
    assert lost_at is not None and max(plans) > 2  # replans happened, the lost UAV's too
    newest = plans[max(plans)]
    assert "1" not in newest["routes"] and engine.tracks[1].route_plan < max(plans)
