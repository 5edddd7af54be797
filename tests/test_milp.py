"""Exact models P1, P2, P3: brute force on tiny instances, invariants, bounds, the CLI.

The brute force below is written from the problem statement only: on a metric
complete graph an optimal plan visits every node at most once (a revisit can be
shortcut), so P1/P2 are "split the nodes among the UAVs and fly each share in the
best order", and P3 is "pick for each UAV a set it can fly in the best order".
"""

from __future__ import annotations

import csv
import itertools
import math

import highspy
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from strategies import instances
from swarmsearch import (
    InfeasibleError,
    Instance,
    Plan,
    SwarmSearchError,
    TooLargeError,
    generators,
    plan,
)
from swarmsearch.cli import main
from swarmsearch.experiments.optimality import scaled_instance
from swarmsearch.milp import build, decode_walk, solve

HEURISTICS = ("gb", "dp", "cv-opt", "cv-ax")
RTOL = 1e-6


# -- brute force, independent of the models --------------------------------------------------
def _arc(inst: Instance, i: int, j: int) -> float:
    dx, dy = inst.coords[j] - inst.coords[i]
    return math.hypot(dx, dy) / inst.speed


def _best_path(inst: Instance, start: int, nodes: tuple[int, ...]) -> float:
    """Shortest flight from ``start`` through all ``nodes`` (any order) to the source."""
    best = math.inf
    for perm in itertools.permutations(nodes):
        seq = (start, *perm, inst.source)
        best = min(best, sum(_arc(inst, a, b) for a, b in itertools.pairwise(seq)))
    return best


def _fits(inst: Instance, k: int, time: float) -> bool:
    return inst.within_budget(time, k)  # the instance's own tolerance rule


def _pool(inst: Instance) -> list[int]:
    return [v for v in range(inst.n) if v != inst.source and v not in inst.starts]


def _subsets(items: list[int]) -> list[tuple[int, ...]]:
    return [c for r in range(len(items) + 1) for c in itertools.combinations(items, r)]


def brute_min_cover(inst: Instance) -> float | None:
    """Least total flight time visiting every node, or None if the budgets cannot."""
    pool = _pool(inst)
    tables = [
        {frozenset(sub): _best_path(inst, p, sub) for sub in _subsets(pool)} for p in inst.starts
    ]
    best = math.inf
    for owner in itertools.product(range(inst.n_uavs), repeat=len(pool)):
        shares = [frozenset(v for v, o in zip(pool, owner) if o == k) for k in range(inst.n_uavs)]
        times = [tables[k][share] for k, share in enumerate(shares)]
        if all(_fits(inst, k, t) for k, t in enumerate(times)):
            best = min(best, sum(times))
    return None if best == math.inf else best


def brute_max_score(inst: Instance) -> float:
    """Highest score of the distinct nodes visited within the budgets."""
    pool = _pool(inst)
    options = [
        [frozenset(sub) for sub in _subsets(pool) if _fits(inst, k, _best_path(inst, p, sub))]
        for k, p in enumerate(inst.starts)
    ]
    base = {inst.source, *inst.starts}
    best = 0.0
    for choice in itertools.product(*options):
        seen = base.union(*choice)
        best = max(best, float(sum(inst.scores[v] for v in seen)))
    return best


def _tiny(seed: int, n: int, n_uavs: int, budget: tuple[float, float], **kw) -> Instance:
    gen = np.random.default_rng(seed)
    coords = gen.uniform(0, 1000, size=(n, 2))
    budgets = gen.uniform(*budget, size=n_uavs).tolist()
    return Instance(coords, source=0, speed=10.0, budgets=budgets, **kw)


def _check(result: Plan) -> None:
    assert result.is_feasible(), result.violations()
    for k, tour in enumerate(result.tours):
        assert tour[0] == result.instance.starts[k] and tour[-1] == result.instance.source


# -- decoding and the paper's Fig. 2 ----------------------------------------------------------
def test_decode_walk_uses_every_arc_and_may_repeat_a_node() -> None:
    flows = {(0, 1): 1, (1, 2): 1, (2, 3): 1, (3, 2): 1, (2, 0): 1}
    walk = decode_walk(flows, 0, 0)
    assert walk[0] == walk[-1] == 0
    assert sorted(itertools.pairwise(walk)) == sorted(flows)
    assert walk.count(2) == 2
    assert decode_walk({}, 0, 0) == [0, 0]
    path = decode_walk({(3, 1): 1, (1, 0): 1, (0, 2): 1, (2, 0): 1}, 3, 0)
    assert path[0] == 3 and path[-1] == 0 and len(path) == 5


def _accepts(kind: str, inst: Instance, flow: dict[tuple[int, int], int]) -> bool:
    """Whether model ``kind`` (without lazy rows) has a solution with exactly ``flow``."""
    model = build(inst, kind)
    h = model.builder.highs(maximise=False)
    for (i, j), col in np.ndenumerate(model.x[0]):
        if col >= 0:
            v = float(flow.get((i, j), 0))
            h.changeColBounds(int(col), v, v)
        else:
            assert (i, j) not in flow
    h.run()
    return h.getModelStatus() == highspy.HighsModelStatus.kOptimal


def test_fig2_p2_keeps_a_cycle_hanging_off_another_p1_does_not() -> None:
    # s=0 -> 1 -> 2 -> 0 with the loop 2 -> 3 -> 2 hanging off node 2 (never through s).
    inst = Instance([[0, 0], [100, 0], [100, 100], [200, 100]], 0, 10.0, [1000.0])
    flow = {(0, 1): 1, (1, 2): 1, (2, 3): 1, (3, 2): 1, (2, 0): 1}
    # every set Q not holding s that the walk enters is left again: all rows (9) hold
    for r in range(1, 4):
        for q in itertools.combinations((1, 2, 3), r):
            inside = any(i in q and j in q for i, j in flow)
            leaving = sum(m for (i, j), m in flow.items() if i in q and j not in q)
            assert leaving >= 1 or not inside
    assert _accepts("p2", inst, flow)
    assert not _accepts("p1", inst, flow)  # MTZ: u3 > u2 > u3


def test_p2_rows_9_cut_a_cycle_away_from_the_source() -> None:
    inst = Instance([[0, 0], [100, 0], [100, 100], [200, 100]], 0, 10.0, [1000.0])
    # Without (9): 0 -> 1 -> 0 plus the disconnected 2 -> 3 -> 2 (40 s) covers every node.
    model = build(inst, "p2")
    h = model.builder.highs(maximise=False)
    h.run()
    assert h.getInfo().objective_function_value == pytest.approx(40.0)
    result = solve(inst, "p2")
    assert result.status == "optimal"
    assert result.cuts > 0
    assert result.objective == pytest.approx(brute_min_cover(inst))
    assert sorted(set(result.tours[0])) == [0, 1, 2, 3]


# -- brute force on tiny instances ---------------------------------------------------------------
@pytest.mark.parametrize(
    ("seed", "n", "n_uavs", "budget"),
    [(0, 6, 1, (300, 400)), (1, 7, 2, (150, 250)), (2, 7, 2, (100, 200)), (3, 6, 2, (60, 120))],
)
def test_p1_and_p2_match_brute_force(seed: int, n: int, n_uavs: int, budget) -> None:
    inst = _tiny(seed, n, n_uavs, budget)
    expected = brute_min_cover(inst)
    for kind, options in (("p1", {}), ("p1", {"strengthen": False}), ("p2", {})):
        if expected is None:
            with pytest.raises(InfeasibleError):
                plan(inst, kind, **options)
            continue
        result = plan(inst, kind, **options)
        _check(result)
        assert len(result.visited) == inst.n
        assert result.info["status"] == "optimal"
        assert result.total_time == pytest.approx(expected, rel=RTOL)
        assert result.info["objective"] == pytest.approx(result.total_time, rel=1e-9)
        assert result.info["bound"] <= result.total_time * (1 + RTOL)


@pytest.mark.parametrize(
    ("seed", "n", "n_uavs", "budget", "scored"),
    [(4, 7, 1, (80, 140), False), (5, 7, 2, (80, 160), False), (6, 7, 2, (50, 120), True)],
)
def test_p3_matches_brute_force(seed: int, n: int, n_uavs: int, budget, scored: bool) -> None:
    scores = np.random.default_rng(seed + 100).integers(1, 6, size=n) if scored else None
    inst = _tiny(seed, n, n_uavs, budget, scores=scores)
    result = plan(inst, "p3")
    _check(result)
    assert result.info["status"] == "optimal"
    assert result.score == pytest.approx(brute_max_score(inst))
    assert result.info["objective"] == pytest.approx(result.score)


def test_start_nodes_match_brute_force() -> None:
    inst = _tiny(7, 6, 2, (150, 220)).replace(starts=[3, 0])
    expected = brute_min_cover(inst)
    assert expected is not None
    for kind in ("p1", "p2"):
        result = plan(inst, kind)
        _check(result)
        assert result.total_time == pytest.approx(expected, rel=RTOL)
    small = inst.replace(budgets=[b * 0.6 for b in inst.budgets])
    result = plan(small, "p3")
    _check(result)
    assert result.score == pytest.approx(brute_max_score(small))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(inst=instances(max_nodes=5, max_uavs=2))
def test_all_models_match_brute_force_on_awkward_instances(inst: Instance) -> None:
    # integer coordinates (ties, coincident nodes), any source, start nodes, tight budgets
    want = brute_min_cover(inst)
    for kind in ("p1", "p2"):
        if want is None:
            with pytest.raises(InfeasibleError):
                plan(inst, kind)
            continue
        result = plan(inst, kind)
        _check(result)
        assert len(result.visited) == inst.n
        assert result.total_time == pytest.approx(want, rel=RTOL, abs=1e-9)
    result = plan(inst, "p3")
    _check(result)
    assert result.score == pytest.approx(brute_max_score(inst))


def test_p1_and_p2_optima_coincide_on_metric_instances() -> None:
    # The paper's Fig. 2 needs a graph without some arcs. On a complete euclidean graph a
    # revisit (which P2 allows and P1 mostly does not) can always be shortcut by the
    # triangle inequality, so the two optima are equal: checked here on random instances.
    for seed in range(10, 18):
        inst = _tiny(seed, 7, 2, (150, 300))
        one, two = solve(inst, "p1"), solve(inst, "p2")
        assert one.status == two.status
        if one.status == "infeasible":
            continue
        assert one.status == "optimal"
        assert one.objective == pytest.approx(two.objective, rel=RTOL)


# -- bounds against the heuristics ---------------------------------------------------------------
@pytest.mark.parametrize(("n", "n_uavs", "kinds"), [(10, 2, ("p1", "p2")), (12, 3, ("p2",))])
def test_p1_p2_are_no_worse_than_any_full_cover_heuristic(n: int, n_uavs: int, kinds) -> None:
    inst = generators.random(n, 2000, 3000, n_uavs=n_uavs, rng=2)
    exact = {kind: plan(inst, kind) for kind in kinds}
    for result in exact.values():
        _check(result)
        assert result.info["status"] == "optimal"
        assert result.total_time == pytest.approx(exact[kinds[0]].total_time, rel=RTOL)
    best = exact[kinds[0]].total_time
    covered = 0
    for name in HEURISTICS:
        heuristic = plan(inst, name)
        if heuristic.is_feasible() and len(heuristic.visited) == inst.n:
            covered += 1
            assert best <= heuristic.total_time * (1 + RTOL)
    assert covered > 0  # the comparison did happen


@pytest.mark.parametrize(("seed", "n_uavs"), [(0, 2), (1, 3)])
def test_p3_is_no_worse_than_any_heuristic(seed: int, n_uavs: int) -> None:
    inst = scaled_instance(11, n_uavs, np.random.default_rng(seed), 0.5)
    exact = plan(inst, "p3")
    _check(exact)
    assert exact.info["status"] == "optimal"
    assert exact.info["bound"] >= exact.score - 1e-6
    for name in HEURISTICS:
        heuristic = plan(inst, name)
        if heuristic.is_feasible():
            assert exact.score >= heuristic.score
            assert len(exact.visited) >= len(heuristic.visited)


# -- errors, limits, options ---------------------------------------------------------------------
def test_p1_infeasible_raises() -> None:
    # every node is reachable, but the two UAVs can afford one far node each out of three
    inst = Instance([[0, 0], [1000, 0], [0, 1000], [-1000, 0]], 0, 10.0, [201.0, 201.0])
    for kind in ("p1", "p2"):
        with pytest.raises(InfeasibleError, match="cannot cover"):
            plan(inst, kind)
    assert len(plan(inst, "p3").visited) == 3
    unreachable = inst.replace(budgets=[150.0, 150.0])
    with pytest.raises(InfeasibleError):
        plan(unreachable, "p1")
    assert plan(unreachable, "p3").tours == ((0, 0), (0, 0))


def test_size_limits_are_refused() -> None:
    with pytest.raises(TooLargeError, match="heuristic"):
        plan(generators.random(31, rng=0), "p1")
    with pytest.raises(TooLargeError):
        plan(generators.random(41, rng=0), "p3")


def _check_bound(result: Plan, maximise: bool) -> None:
    """What an exact planner says about its answer: status, and a bound only if it has one."""
    info = result.info
    objective = result.score if maximise else result.total_time
    assert info["objective"] == pytest.approx(objective, rel=1e-9)
    assert info["status"] in ("optimal", "time limit")
    if info["bound"] is None:
        # honestly no bound yet (HiGHS stopped before its first dual bound): then no gap
        # either, and no claim of optimality
        assert info["gap"] is None
        assert info["status"] == "time limit"
        return
    assert math.isfinite(info["bound"]) and math.isfinite(info["gap"])
    if maximise:
        assert info["bound"] >= objective - 1e-6
    else:
        assert info["bound"] <= objective * (1 + RTOL)
    assert info["gap"] == pytest.approx(abs(info["bound"] - objective) / abs(objective), abs=1e-9)
    if info["status"] == "optimal":
        assert info["gap"] <= 1e-4  # HiGHS' optimality tolerance (ours is tighter)


@pytest.mark.parametrize("limit", [0.01, 0.2])
def test_time_limit_gives_a_plan_with_a_bound_or_a_clear_error(limit: float) -> None:
    inst = scaled_instance(30, 3, np.random.default_rng(5), 0.5)
    # P3 always has an incumbent (everyone flies home), so a short limit still gives a plan
    result = plan(inst, "p3", time_limit=limit)
    _check(result)
    _check_bound(result, maximise=True)
    full = generators.random(25, 2000, 3000, n_uavs=3, rng=5)
    try:
        covered = plan(full, "p1", time_limit=limit / 4)
    except SwarmSearchError as err:
        assert not isinstance(err, InfeasibleError)  # the budgets do cover every node
        assert "no solution within the time limit" in str(err)
    else:
        _check(covered)
        assert len(covered.visited) == full.n
        _check_bound(covered, maximise=False)


def test_no_bound_yet_is_reported_as_none_not_a_number() -> None:
    """The JSON-ready summary never carries inf or nan: an unknown bound is None."""
    from swarmsearch.milp.models import MilpResult

    open_ = MilpResult("p3", "time limit", 5.0, math.inf, math.inf, 0.1, [[0, 0]])
    info = open_.info()
    assert info["bound"] is None and info["gap"] is None
    assert info["objective"] == 5.0 and info["status"] == "time limit"


def test_every_uav_flies_option() -> None:
    inst = _tiny(1, 7, 2, (400, 500))
    free = plan(inst, "p2")
    forced = plan(inst, "p2", every_uav_flies=True)
    _check(forced)
    assert all(len(t) >= 3 for t in forced.tours)
    assert forced.total_time >= free.total_time * (1 - RTOL)


# -- the experiment command ---------------------------------------------------------------------
def test_optimality_experiment_end_to_end(tmp_path, capsys) -> None:
    out = tmp_path / "opt.csv"
    code = main(["experiment", "optimality", "--nodes", "8", "--runs", "2", "-o", str(out)])
    assert code == 0
    printed = capsys.readouterr()
    assert "instance 2/2" in printed.err
    for name in HEURISTICS:
        assert name in printed.out
    with out.open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * len(HEURISTICS)
    for row in rows:
        assert row["p3_status"] == "optimal"
        assert 1 <= int(row["visited"]) <= int(row["optimum"]) <= 8
        assert int(row["gap_nodes"]) == int(row["optimum"]) - int(row["visited"])
    assert main(["experiment", "optimality", "--runs", "1", "-o", str(tmp_path / "x.txt")]) == 2
