"""The swarm planner and the PyVRP / OR-Tools baselines."""

from __future__ import annotations

import itertools
import subprocess
import sys
from functools import cache

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from needs import need_module
from reference import best_path_time, independent_violations, leg_time, tour_time
from strategies import instances
from swarmsearch import Instance, Plan, generators
from swarmsearch.errors import InfeasibleError, UnsupportedError
from swarmsearch.planners import plan

ITER = 24


def _free(inst: Instance) -> list[int]:
    return [v for v in range(inst.n) if v != inst.source and v not in inst.starts]


def brute_force(inst: Instance) -> dict[str, float]:
    """Best score, least total time and least makespan by enumerating every assignment."""
    free = _free(inst)

    @cache
    def best(k: int, nodes: tuple[int, ...]) -> float:
        return best_path_time(inst, inst.starts[k], nodes, k)

    top, total, span = 0.0, np.inf, np.inf
    fixed = float(inst.scores[sorted({inst.source, *inst.starts})].sum())
    for owner in itertools.product(range(-1, inst.n_uavs), repeat=len(free)):
        groups = [tuple(v for v, o in zip(free, owner) if o == k) for k in range(inst.n_uavs)]
        times = [best(k, nodes) for k, nodes in enumerate(groups)]
        if not all(inst.within_budget(t, k) for k, t in enumerate(times)):
            continue
        score = sum(inst.scores[v] for v, o in zip(free, owner) if o >= 0)
        top = max(top, score)
        if min(owner, default=0) >= 0:
            total, span = min(total, sum(times)), min(span, max(times))
    return {"score": fixed + top, "total": total, "makespan": span}


def tiny(seed: int, n: int = 7, k: int = 2, slack: float = 1.0) -> Instance:
    gen = np.random.default_rng(seed)
    coords = gen.uniform(0, 100, size=(n, 2))
    starts = [0, int(gen.integers(0, n))][:k]
    inst = Instance(
        coords,
        source=0,
        speed=1.0,
        budgets=[0.0] * k,
        starts=starts,
        scores=gen.integers(1, 10, size=n).astype(float),
    )
    budgets = [inst.travel_time(st, 0) + gen.uniform(40, 160) * slack for st in inst.starts]
    return inst.replace(budgets=budgets)


def windy(seed: int, n: int = 7, k: int = 2, slack: float = 1.0) -> Instance:
    """A tiny instance with the whole flight model: wind, two speeds, overheads."""
    gen = np.random.default_rng(1000 + seed)
    speeds = [1.0, 1.6][:k]
    strength, angle = gen.uniform(0.3, 0.8), gen.uniform(0, 2 * np.pi)
    inst = tiny(seed, n, k, slack).replace(
        speeds=speeds,
        wind=(strength * np.cos(angle), strength * np.sin(angle)),
        waypoint_time=float(gen.uniform(0, 5)),
        takeoff_time=[3.0, 1.0][:k],
        landing_time=2.0,
    )
    budgets = [
        tour_time(inst, [st, 0], q) + 4.0 + gen.uniform(40, 160) * slack
        for q, st in enumerate(inst.starts)
    ]
    return inst.replace(budgets=budgets)


@st.composite
def flight_instances(draw):
    """Small instances with wind below every airspeed, mixed speeds and overheads."""
    inst = draw(instances(max_nodes=12, max_uavs=3))
    k = inst.n_uavs
    speeds = [inst.speed * draw(st.sampled_from([0.5, 1.0, 1.5])) for _ in range(k)]
    strength = draw(st.floats(0, 0.9)) * min(speeds)
    angle = draw(st.floats(0, 2 * np.pi))
    inst = inst.replace(
        speeds=speeds,
        wind=(strength * np.cos(angle), strength * np.sin(angle)),
        waypoint_time=draw(st.sampled_from([0.0, 0.5, 3.0])),
        takeoff_time=draw(st.sampled_from([0.0, 2.0])),
    )
    # budgets that afford take-off and landing (a UAV that cannot is a front-door matter)
    budgets = [
        inst.takeoff_time[q] + leg_time(inst, q, start, inst.source)
        + draw(st.floats(0, 1)) * 300 / min(speeds)
        for q, start in enumerate(inst.starts)
    ]  # fmt: skip
    return inst.replace(budgets=budgets)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(flight_instances(), st.sampled_from(["latency", "coverage"]))
def test_feasible_in_wind_with_mixed_speeds(inst: Instance, objective: str) -> None:
    p = plan(inst, "swarm", iterations=ITER, objective=objective)
    assert independent_violations(inst, p.tours) == []
    assert p.is_feasible(), p.violations()
    assert p.score >= max(plan(inst, "gb").score, plan(inst, "dp").score) - 1e-9


@pytest.mark.parametrize("seed", range(10))
def test_optimal_score_in_wind_with_mixed_speeds(seed: int) -> None:
    inst = windy(seed)
    assert not inst.calm and len(set(inst.speeds)) == 2
    p = plan(inst, "swarm", iterations=300, objective="coverage")
    assert independent_violations(inst, p.tours) == []
    assert p.score == pytest.approx(brute_force(inst)["score"])


@pytest.mark.parametrize("seed", range(4))
def test_total_time_in_wind_matches_brute_force(seed: int) -> None:
    inst = windy(seed, n=6, slack=4.0)
    ref = brute_force(inst)
    assert np.isfinite(ref["total"])
    p = plan(inst, "swarm", objective="total-time", iterations=60)
    assert independent_violations(inst, p.tours) == [] and p.coverage == 1.0
    assert p.total_time == pytest.approx(ref["total"], rel=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_local_search_prices_reversals_in_wind(seed: int) -> None:
    """After the local search no reversal of a tour segment shortens it (checked with the
    plain wind triangle): a reversal priced as if legs took as long both ways fails this."""
    from swarmsearch.planners import _swarm_kernels as kern
    from swarmsearch.planners import swarm as sw

    gen = np.random.default_rng(seed)
    inst = Instance(
        gen.uniform(0, 100, size=(11, 2)), source=0, speed=1.0, budgets=[1e6],
        wind=(0.7 * np.cos(seed), 0.7 * np.sin(seed)), waypoint_time=2.0,
    )  # fmt: skip
    ctx = sw._context(inst, sw._node_weights(inst, every_node=False), np.array([1e6]))
    start = [0, *gen.permutation(np.arange(1, 11)).tolist(), 0]
    st_ = sw._state(ctx, [start])
    sw._settle(ctx, st_, None)
    tour = sw._tours(st_)[0]
    assert sorted(tour) == sorted(start)
    best = tour_time(inst, tour)
    assert kern.time_of(st_) == pytest.approx(best, rel=1e-12)
    for i in range(1, len(tour) - 2):
        for j in range(i + 1, len(tour) - 1):
            flipped = tour[:i] + tour[i : j + 1][::-1] + tour[j + 1 :]
            assert tour_time(inst, flipped) >= best - 1e-9, (i, j)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(instances(max_nodes=14, max_uavs=3))
def test_feasible_and_no_worse_than_gb_dp(inst: Instance) -> None:
    p = plan(inst, "swarm", iterations=ITER)
    assert p.is_feasible(), p.violations()
    assert p.score >= max(plan(inst, "gb").score, plan(inst, "dp").score) - 1e-9


@pytest.mark.parametrize("gen", ["grid", "random"])
def test_feasible_and_no_worse_on_larger(gen: str) -> None:
    inst = (
        generators.grid(8, 10, 800, 1000, rng=3)
        if gen == "grid"
        else generators.random(120, 2000, 3000, rng=3, budget_min=5, budget_max=8)
    )
    p = plan(inst, "swarm", iterations=40)
    assert p.is_feasible(), p.violations()
    assert p.coverage >= max(plan(inst, m).coverage for m in ("gb", "dp"))


def test_deterministic_for_seed_and_iterations() -> None:
    inst = generators.random(80, 2000, 3000, n_uavs=3, rng=5, budget_min=4, budget_max=6)
    a = plan(inst, "swarm", rng=11, iterations=30)
    b = plan(inst, "swarm", rng=11, iterations=30)
    assert a.tours == b.tours


@pytest.mark.parametrize("seed", range(12))
def test_optimal_score_on_tiny_instances(seed: int) -> None:
    inst = tiny(seed)
    p = plan(inst, "swarm", iterations=60)
    assert p.is_feasible()
    assert p.score == pytest.approx(brute_force(inst)["score"])


@pytest.mark.parametrize("seed", range(6))
def test_cover_all_objectives_match_brute_force(seed: int) -> None:
    inst = tiny(seed, n=6, slack=4.0)
    ref = brute_force(inst)
    assert np.isfinite(ref["total"])
    total = plan(inst, "swarm", objective="total-time", iterations=60)
    span = plan(inst, "swarm", objective="makespan", iterations=60)
    for p in (total, span):
        assert p.is_feasible() and p.coverage == 1.0
    assert total.total_time == pytest.approx(ref["total"], rel=1e-9)
    assert span.makespan == pytest.approx(ref["makespan"], rel=2e-3)
    assert span.makespan <= total.makespan + 1e-9


def test_makespan_splits_the_work() -> None:
    inst = Instance([[0, 0], [-1, 0], [1, 0]], source=0, speed=1.0, budgets=[10.0, 10.0])
    assert plan(inst, "swarm", objective="total-time", iterations=8).total_time == pytest.approx(4)
    span = plan(inst, "swarm", objective="makespan", iterations=8)
    assert span.makespan == pytest.approx(2, rel=2e-3)


@pytest.mark.parametrize("objective", ["total-time", "makespan"])
def test_cover_all_infeasible(objective: str) -> None:
    inst = Instance([[0, 0], [1, 0], [50, 0]], source=0, speed=1.0, budgets=[10.0, 10.0])
    with pytest.raises(InfeasibleError, match="node 2"):
        plan(inst, "swarm", objective=objective, iterations=4)
    p = plan(inst, "swarm", objective=objective, iterations=4, fallback=True)
    assert p.is_feasible() and p.info["fallback"] and p.coverage == pytest.approx(2 / 3)


def test_bad_objective() -> None:
    with pytest.raises(UnsupportedError, match="objective"):
        plan(tiny(0), "swarm", objective="fastest")


def test_time_limit_alone_gives_a_feasible_plan() -> None:
    inst = generators.grid(10, 10, 1000, 1000, rng=2, budget_min=3, budget_max=5)
    p = plan(inst, "swarm", time_limit=0.2)
    assert p.is_feasible() and p.info["objective"] == "latency"


@pytest.mark.parametrize("method, module", [("pyvrp", "pyvrp"), ("ortools", "ortools")])
def test_baselines_feasible(method: str, module: str) -> None:
    need_module(module, "pip install -e '.[baselines]'")
    inst = generators.random(40, 2000, 3000, n_uavs=3, rng=1, budget_min=4, budget_max=6)
    inst = inst.replace(starts=[0, 5, 9])
    p = plan(inst, method, time_limit=0.5)
    assert p.is_feasible(), p.violations()
    assert p.coverage > max(1, len(set(inst.starts))) / inst.n
    assert p.score >= plan(inst, "gb").score * 0.8


class _Clock:
    """A stand-in for ``time.perf_counter`` that moves on by ``tick`` seconds per reading."""

    def __init__(self, tick: float) -> None:
        self.now, self.tick, self.readings = 1000.0, tick, 0

    def perf_counter(self) -> float:
        self.now += self.tick
        self.readings += 1
        return self.now


@pytest.mark.parametrize("objective", ["coverage", "total-time"])
def test_time_limit_is_kept_on_the_planners_own_clock(monkeypatch, objective: str) -> None:
    """The search stops at its time limit as its clock tells it (no wall clock here).

    The planner's clock is replaced by one that advances a fixed step per reading, so a
    search that ignored its deadline would run on (and the test would hang), and one
    that stopped too early would read the clock far fewer times than the limit allows.
    """
    from swarmsearch.planners import swarm as sw

    inst = generators.random(100, 2000, 3000, n_uavs=3, rng=4, budget_min=4, budget_max=6)
    if objective != "coverage":
        inst = inst.replace(budgets=[1e6] * inst.n_uavs)  # full coverage is easy
    clock = _Clock(tick=1e-2)  # about 30 readings in 0.3 s: a few batches of iterations
    monkeypatch.setattr(sw, "time", clock)
    began = clock.now
    p = plan(inst, "swarm", time_limit=0.3, objective=objective)
    spent = clock.now - began
    assert p.is_feasible(), p.violations()
    assert p.info["iterations"] > 0  # it did search
    # it stops within a few clock readings of the limit: not much before, never far after
    assert 0.3 * 0.5 <= spent <= 0.3 + 10 * clock.tick


def test_weighted_top_like_instance_is_feasible_and_deterministic() -> None:
    gen = np.random.default_rng(7)
    coords = gen.uniform(0, 50, size=(60, 2))
    inst = Instance(
        coords,
        source=59,
        speed=1.0,
        budgets=[60.0, 45.0, 30.0],
        starts=[0, 0, 0],
        scores=gen.integers(1, 50, size=60).astype(float),
    )
    a = plan(inst, "swarm", rng=3, iterations=50)
    b = plan(inst, "swarm", rng=3, iterations=50)
    assert a.is_feasible(), a.violations()
    assert a.tours == b.tours
    assert a.score >= max(plan(inst, "gb").score, plan(inst, "dp").score) - 1e-9


def test_a_new_best_is_kept_even_when_it_costs_more_than_its_weight() -> None:
    """The iterated search ranks by score first: a recreate that adds a node is kept.

    Node 4 lies far off the line of nodes 1-3 but within the budget; the starting plan
    leaves it out. Every recreate inserts it, for far more flight time than the score
    weight of one node, so a test on ``weight * score - time`` alone (at temperature 0)
    would throw every such candidate away.
    """
    from swarmsearch.planners import _swarm_kernels as kern
    from swarmsearch.planners import swarm as sw

    inst = Instance([[0, 0], [1, 0], [2, 0], [3, 0], [0, 50]], source=0, speed=1.0, budgets=[200])
    ctx = sw._context(inst, sw._node_weights(inst, every_node=False), np.array([200.0]))
    best = sw._state(ctx, [[0, 1, 2, 3, 0]])
    assert ctx.weight < 2 * inst.travel_time(0, 4)  # the node is "not worth" its detour
    cur, cand = sw._copy(best), sw._copy(best)
    gains = kern.ils_batch(
        cur, best, cand, ctx.pb, ctx.buf, 4, 0, 0.0, ctx.weight, -np.inf, ctx.params, ctx.stats
    )
    assert gains >= 1
    assert sorted(sw._tours(best)[0]) == [0, 0, 1, 2, 3, 4]


def test_trace_and_progress_report_every_new_best() -> None:
    inst = generators.random(80, 2000, 3000, n_uavs=3, rng=5, budget_min=4, budget_max=6)
    calls: list[tuple[float, float, float]] = []
    p = plan(inst, "swarm", rng=2, iterations=40, objective="coverage",
             progress=lambda *point: calls.append(point))  # fmt: skip
    seconds = assert_trace(inst, p, calls)
    assert 0 <= seconds[-1] <= p.runtime


def assert_trace(inst: Instance, p: Plan, calls: list) -> list[float]:
    """The trace is what ``progress`` was told, in time order, its scores rising to the
    plan's own; returns its seconds."""
    trace = [list(point) for point in p.info["trace"]]
    assert trace and trace == [list(c) for c in calls]
    seconds, scores = [t[0] for t in trace], [t[1] for t in trace]
    assert seconds == sorted(seconds) and scores == sorted(scores)
    fixed = {inst.source, *inst.starts}
    assert scores[-1] == pytest.approx(sum(inst.scores[v] for v in p.visited if v not in fixed))
    return seconds


def test_a_bad_progress_callback_is_refused() -> None:
    with pytest.raises(UnsupportedError, match="progress"):
        plan(tiny(0), "swarm", progress=3)


def test_first_call_reports_the_kernel_load(monkeypatch, caplog) -> None:
    from swarmsearch.planners import swarm as sw

    plan(tiny(0), "swarm", iterations=1)
    monkeypatch.setattr(sw, "_READY", False)
    p = plan(tiny(1), "swarm", iterations=1)
    assert p.info["compile_time"] >= 0 and p.info["compiled"] is False
    assert "compile_time" not in plan(tiny(1), "swarm", iterations=1).info
    # a compile (numba's cache missed) is said on stderr
    counts = iter([0, 5])
    monkeypatch.setattr(sw, "_READY", False)
    monkeypatch.setattr(sw, "_cache_misses", lambda: next(counts))
    with caplog.at_level("WARNING", logger="swarmsearch"):
        p = plan(tiny(2), "swarm", iterations=1)
    assert p.info["compiled"] is True and "swarmsearch warmup" in caplog.text


def test_latency_objective_spreads_the_work() -> None:
    """On loose budgets coverage alone leaves UAVs at home; latency uses them all."""
    inst = generators.grid(8, 8, 800, 800, n_uavs=3, rng=2, budget_min=15, budget_max=20)
    cover = plan(inst, "swarm", iterations=30, objective="coverage")
    fast = plan(inst, "swarm", iterations=30, objective="latency")
    assert fast.is_feasible() and fast.coverage == cover.coverage == 1.0
    assert fast.info["latency_phase"] is True
    assert all(len(t) > 2 for t in fast.tours)
    assert fast.latency < 0.8 * cover.latency


#: Run in a fresh interpreter (another test of this process may have loaded a kernel's
#: specialization already): warm up, then plan on fields that reach the set-up's other
#: paths, and print the kernels that gained a specialization (compiled or loaded) in a call.
_WARM_PROBE = """
import sys
import numpy as np
from swarmsearch import Instance, generators
from swarmsearch import _airspace_kernels, _matrix_kernel
from swarmsearch.planners import _nearest_kernels, _swarm_kernels, plan
from swarmsearch.planners.swarm import warmup

warmup()
mods = (_swarm_kernels, _nearest_kernels, _matrix_kernel, _airspace_kernels)
kernels = [f for m in mods for f in vars(m).values() if hasattr(f, "signatures")]
before = [len(f.signatures) for f in kernels]
rng = np.random.default_rng(4)
n, uavs, clustered, wind, workers = map(int, sys.argv[1:6])
if clustered:  # blobs far apart: clusters confine the lists (bridges, route-first seed)
    centres = rng.uniform(0, 6000, size=(6, 2))
    xy = np.vstack([[0.0, 0.0], *(c + rng.normal(0, 60, size=(n // 6, 2)) for c in centres)])
    inst = Instance(xy, source=0, speed=10.0, budgets=[900.0] * uavs)
else:
    inst = generators.random(n, 2000, 2000, n_uavs=uavs, rng=3, budget_min=5, budget_max=5)
if wind:  # asymmetric legs: the neighbour lists come from c + c.T, a writable array
    inst = inst.replace(wind=(3.0, 1.0))
if len(sys.argv) > 6:  # a no-fly zone: the legs are routed around it in the set-up
    from shapely.geometry import box
    from swarmsearch.airspace import Airspace

    from shapely.geometry import Point

    zone = box(*map(float, sys.argv[6].split(",")))
    xy = np.asarray(inst.coords)
    keep = [v for v in range(inst.n) if not zone.buffer(1.0).contains(Point(xy[v]))]
    inst = Instance(xy[keep], source=keep.index(inst.source), speed=10.0,
                    budgets=list(inst.budgets), airspace=Airspace.build(zone, margin=0.0))
plan(inst, "swarm", rng=0, iterations=20, workers=workers)
print(",".join(f.__name__ for f, b in zip(kernels, before) if len(f.signatures) > b))
"""


@pytest.mark.parametrize(
    ("n", "n_uavs", "clustered", "wind", "workers", "zone"),
    [(30, 3, 0, 0, 1, ""), (260, 1, 0, 0, 1, ""), (600, 3, 1, 0, 1, ""), (600, 3, 1, 1, 1, ""),
     (1200, 3, 0, 0, 1, ""), (1200, 3, 0, 1, 1, ""), (1200, 3, 1, 1, 1, ""),
     (600, 3, 1, 0, 2, ""), (1200, 3, 0, 1, 2, ""), (300, 3, 0, 0, 1, "800,800,1200,1200")],
)  # fmt: skip
def test_warmup_compiles_every_kernel_a_call_uses(
    n: int, n_uavs: int, clustered: int, wind: int, workers: int, zone: str
) -> None:
    """After ``warmup()`` no planning call compiles (or loads) a kernel of its own: one UAV
    above ``INSERTION_SEED_NODES`` runs the tour-then-drop kernels; clustered fields the
    bridges and the route-first seed; wind (asymmetric legs) and more than
    ``GRANULAR_NODES`` nodes other types and kernels of the set-up; parallel chains
    the barrier's kernels; a no-fly zone the routing's. (A kernel compiled inside a call
    took ~1 s of a 1 s limit: the plan was GB's, after 1.4 s.)"""
    args = [str(v) for v in (n, n_uavs, clustered, wind, workers)] + ([zone] if zone else [])
    out = subprocess.run(
        [sys.executable, "-c", _WARM_PROBE, *args], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-2000:]
    new = out.stdout.strip().splitlines()[-1] if out.stdout.strip() else ""
    assert not new, new


def test_a_kernel_compiled_inside_a_call_is_reported(caplog: pytest.LogCaptureFixture) -> None:
    """The safety net behind the warm-up: a kernel that gains a specialization inside a
    call (here a fresh numba function, compiled on its first call) is named in a warning
    (and in ``info["late_kernels"]``, by ``swarm``); one already compiled is not."""
    from numba import njit

    from swarmsearch.planners import swarm as sw

    @njit
    def halve(x: float) -> float:
        return x / 2

    before = sw._specializations([halve])
    halve(3.0)
    with caplog.at_level("WARNING", logger="swarmsearch"):
        assert sw._late_kernels([halve], before) == ["halve"]
    assert "halve inside this call" in caplog.text
    again = sw._specializations([halve])
    halve(5.0)
    assert sw._late_kernels([halve], again) == []
    # a planning call after the warm-up loads nothing of its own
    sw.warmup()
    assert "late_kernels" not in plan(tiny(1), "swarm", iterations=3).info
