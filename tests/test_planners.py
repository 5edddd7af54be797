from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import swarmsearch
from needs import unavailable
from reference import (
    can_cover_all,
    covering_budgets,
    independent_violations,
    reference_dp,
    reference_gb,
)
from strategies import instances
from swarmsearch import (
    InfeasibleError,
    Instance,
    TooLargeError,
    UnsupportedError,
    generators,
)
from swarmsearch.planners import _nearest, christofides

HEURISTICS = ("gb", "dp", "cv-opt", "cv-ax")


# -- GB and DP follow the paper's rules step by step ------------------------------------------
@settings(max_examples=150, deadline=None)
@given(instances(max_nodes=14))
def test_gb_is_the_papers_algorithm_2(inst):
    assert [list(t) for t in swarmsearch.plan(inst, "gb").tours] == reference_gb(inst)


@settings(max_examples=150, deadline=None)
@given(instances(max_nodes=14))
def test_dp_is_the_papers_algorithm_3(inst):
    assert [list(t) for t in swarmsearch.plan(inst, "dp").tours] == reference_dp(inst)


@pytest.mark.parametrize("method", ["gb", "dp"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_spatial_index_gives_the_same_tours_as_the_matrix(monkeypatch, method, seed):
    inst = (
        generators.grid(15, 15, 1500, 1500, n_uavs=3, rng=seed)
        if seed == 0
        else generators.random(400, 2000, 3000, n_uavs=4, rng=seed)
    )
    dense = swarmsearch.plan(inst, method).tours
    monkeypatch.setattr(_nearest, "SPATIAL_THRESHOLD", 0)
    spatial = swarmsearch.plan(inst, method).tours
    assert spatial == dense


@pytest.mark.parametrize("wind", [None, (6.0, -3.0)])
def test_spatial_nearest_survives_rebuilds(wind):
    inst = generators.random(300, 1000, 1000, rng=5).replace(wind=wind, waypoint_time=2.0)
    visited = np.zeros(inst.n, dtype=bool)
    visited[0] = True
    spatial = _nearest.SpatialNearest(inst, visited)
    dense = _nearest.DenseNearest(inst, visited)
    rng = np.random.default_rng(0)
    for step in range(inst.n - 1):
        i = int(rng.integers(inst.n))
        j = dense.nearest(i, 0)
        assert spatial.nearest(i, 0) == j
        assert spatial.nearest_to(i, 0) == dense.nearest_to(i, 0)
        if step % 2:
            j = dense.nearest_to(i, 0)
        dense.visit(j)
        spatial.visit(j)
    assert spatial.nearest(3, 0) is None and dense.nearest(3, 0) is None


# -- the pieces of the Christofides variants --------------------------------------------------
def all_perfect_matchings(items):
    if not items:
        yield []
        return
    first, rest = items[0], items[1:]
    for idx, other in enumerate(rest):
        for tail in all_perfect_matchings(rest[:idx] + rest[idx + 1 :]):
            yield [(first, other), *tail]


@pytest.mark.parametrize("seed", range(6))
def test_exact_matching_is_minimum(seed):
    rng = np.random.default_rng(seed)
    m = int(rng.choice([2, 4, 6, 8]))
    pts = rng.uniform(0, 100, (m, 2))
    cost = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
    best = min(sum(cost[a, b] for a, b in mt) for mt in all_perfect_matchings(list(range(m))))
    got = christofides.exact_matching(cost)
    assert sorted(v for p in got for v in p) == list(range(m))
    assert sum(cost[a, b] for a, b in got) == pytest.approx(best, rel=1e-6)


@pytest.mark.parametrize("seed", range(6))
def test_greedy_matching_is_the_closest_pair_rule(seed):
    rng = np.random.default_rng(seed)
    m = 2 * int(rng.integers(1, 12))
    pts = rng.uniform(0, 100, (m, 2))
    cost = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
    # the textbook greedy: sort all pairs, take each pair whose ends are both free
    free, want = set(range(m)), set()
    for a, b in sorted(itertools.combinations(range(m), 2), key=lambda p: cost[p]):
        if a in free and b in free:
            free -= {a, b}
            want.add((a, b))
    assert set(christofides.greedy_matching(cost)) == want


@given(st.lists(st.tuples(st.integers(0, 5), st.integers(0, 5)), min_size=1, max_size=25))
def test_euler_trail_uses_every_edge_once(edges):
    degree = np.zeros(6, dtype=int)
    for u, v in edges:
        degree[u] += 1
        degree[v] += 1
    odd = np.flatnonzero(degree % 2)
    import networkx as nx

    g = nx.MultiGraph(edges)
    if len(odd) not in (0, 2) or not nx.is_connected(g):
        return
    start = int(odd[0]) if len(odd) else edges[0][0]
    trail = christofides.euler_trail(list(edges), start)
    assert trail[0] == start and len(trail) == len(edges) + 1
    walked = sorted(tuple(sorted(p)) for p in itertools.pairwise(trail))
    assert walked == sorted(tuple(sorted(e)) for e in edges)
    if len(odd) == 2:
        assert trail[-1] == int(odd[1])


@settings(max_examples=60, deadline=None)
@given(instances(max_nodes=10, max_uavs=1))
def test_christofides_tour_is_short_and_complete(inst):
    # tree: a spanning path in index order, so there is something to match
    a = inst.starts[0]
    nodes = list(range(inst.n))
    edges = list(itertools.pairwise(nodes))
    for match in (christofides.exact_matching, christofides.greedy_matching):
        tour = christofides.christofides_tour(inst, nodes, edges, a, match)
        assert tour[0] == a and tour[-1] == inst.source
        assert sorted(set(tour)) == nodes
        inner = tour[1:-1]
        assert len(inner) == len(set(inner))
        tree = inst.path_time(nodes)
        assert inst.path_time(tour) <= 2 * tree + 1e-9


@settings(max_examples=60, deadline=None)
@given(instances(max_nodes=10, max_uavs=1))
def test_double_tree_tour_costs_at_most_twice_the_tree(inst):
    a = inst.starts[0]
    rng = np.random.default_rng(inst.n)
    nodes = [a] if a == inst.source else [a, inst.source]
    edges = [] if a == inst.source else [(a, inst.source)]
    for v in rng.permutation(inst.n).tolist():
        if v not in nodes:
            edges.append((int(rng.choice(nodes)), v))
            nodes.append(v)
    tour = christofides.double_tree_tour(inst, nodes, edges, a)
    assert tour[0] == a and tour[-1] == inst.source
    assert sorted(set(tour)) == sorted(nodes)
    tree = sum(inst.travel_time(u, v) for u, v in edges)
    assert inst.path_time(tour) <= 2 * tree + 1e-9


def round_robin_prim(inst: Instance) -> list[set[int]]:
    """The CV growth rule alone (no budget ever binds): cheapest arc per UAV in turn."""
    taken = {inst.source, *inst.starts}
    trees = [{p, inst.source} for p in inst.starts]
    while len(taken) < inst.n:
        for tree in trees:
            best = min(
                (
                    (inst.travel_time(i, j), j)
                    for i in tree
                    for j in range(inst.n)
                    if j not in taken
                ),
                default=None,
            )
            if best is None:
                break
            tree.add(best[1])
            taken.add(best[1])
    return trees


@pytest.mark.parametrize("method", ["cv-opt", "cv-ax"])
@pytest.mark.parametrize("seed", range(4))
def test_cv_subtrees_grow_round_robin_by_cheapest_arc(method, seed):
    inst = generators.random(40, 1000, 1000, n_uavs=3, rng=seed)
    inst = inst.replace(budgets=[1e9] * 3)
    plan = swarmsearch.plan(inst, method)
    assert [set(t) for t in plan.tours] == round_robin_prim(inst)
    assert plan.coverage == 1.0


@pytest.mark.parametrize("method", ["cv-opt", "cv-ax"])
@pytest.mark.parametrize("maker", [generators.grid, generators.random])
def test_cv_quick_bound_does_not_change_decisions(monkeypatch, method, maker):
    inst = maker(n_uavs=4, rng=3).replace(budgets=[600.0, 900.0, 700.0, 800.0])
    fast = swarmsearch.plan(inst, method)
    # without the tree + greedy-matching bound, every check builds the real tour
    monkeypatch.setattr(christofides, "_matching_cost", lambda instance, k, pairs: np.inf)
    slow = swarmsearch.plan(inst, method)
    assert slow.tours == fast.tours
    assert fast.is_feasible() and fast.coverage < 1.0
    assert slow.info["tour_checks"] == fast.info["tour_checks"] > 0


# -- every planner: feasible and deterministic -------------------------------------------------
def registered():
    return list(swarmsearch.available_planners())


@pytest.mark.parametrize("method", registered())
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(inst=instances(max_nodes=7, max_uavs=2))
def test_every_planner_is_feasible_and_deterministic(method, inst):
    spec = swarmsearch.available_planners()[method]
    if not spec.starts and any(s != inst.source for s in inst.starts):
        with pytest.raises(UnsupportedError):
            swarmsearch.plan(inst, method)
        return
    options: dict = {}
    if spec.time_limit and not spec.exact:
        options["time_limit"] = 0.05  # anytime planners: a short run is enough here
    if "iterations" in spec.options:
        options["iterations"] = 30  # ... and deterministic for a fixed iteration count
    try:
        first = swarmsearch.plan(inst, method, rng=1, **options)
    except UnsupportedError as err:
        if "pip install" in str(err):
            unavailable(str(err))
        raise
    except InfeasibleError:
        # only a model bound to cover every node may refuse, and only when it really cannot
        assert method in COVER_ALL, f"{method} refused an instance every UAV can fly home on"
        assert not can_cover_all(inst), f"{method} called a coverable instance infeasible"
        return
    assert first.is_feasible(), first.violations()
    assert independent_violations(inst, first.tours) == []
    if spec.time_limit and not spec.exact and "iterations" not in spec.options:
        return  # a pure time limit is not deterministic
    assert swarmsearch.plan(inst, method, rng=1, **options).tours == first.tours


#: Planners and options whose objective is to visit every node (minimum total or longest
#: flight time): they may answer InfeasibleError, and must not when the budgets cover all.
COVER_ALL_RUNS = [
    ("p1", {}),
    ("p2", {}),
    ("swarm", {"objective": "total-time", "iterations": 30}),
    ("swarm", {"objective": "makespan", "iterations": 30}),
]
COVER_ALL = {name for name, _ in COVER_ALL_RUNS}


@pytest.mark.parametrize(
    ("method", "options"),
    COVER_ALL_RUNS,
    ids=[f"{m}-{o.get('objective', '')}" for m, o in COVER_ALL_RUNS],
)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(inst=instances(max_nodes=7, max_uavs=2))
def test_cover_all_planners_cover_an_instance_feasible_by_construction(method, options, inst):
    """Budgets with which any one UAV could visit everything: no InfeasibleError allowed."""
    inst = inst.replace(budgets=covering_budgets(inst))
    result = swarmsearch.plan(inst, method, rng=1, **options)
    assert independent_violations(inst, result.tours) == []
    assert result.is_feasible() and result.coverage == 1.0
    assert set(result.visited) == set(range(inst.n))


@pytest.mark.parametrize("method", HEURISTICS)
@pytest.mark.parametrize("maker", [generators.grid, generators.random])
def test_heuristics_on_paper_sized_instances(method, maker):
    inst = maker(n_uavs=5, rng=11)
    plan = swarmsearch.plan(inst, method)
    assert independent_violations(inst, plan.tours) == []
    assert plan.coverage > 0.5


# -- the front door ------------------------------------------------------------------------------
def test_front_door_refuses_what_a_planner_cannot_do():
    inst = generators.grid(5, 5, 500, 500, n_uavs=2, rng=0)
    with pytest.raises(UnsupportedError, match="unknown algorithm 'nope'"):
        swarmsearch.plan(inst, "nope")
    with pytest.raises(UnsupportedError, match="time limit"):
        swarmsearch.plan(inst, "gb", time_limit=1.0)
    with pytest.raises(UnsupportedError, match="no option 'depth'"):
        swarmsearch.plan(inst, "gb", depth=3)
    with pytest.raises(UnsupportedError, match="reserve"):
        swarmsearch.plan(inst, "gb", reserve=1.5)


def test_uav_that_cannot_fly_home_is_infeasible():
    inst = Instance([[0, 0], [100, 0]], source=0, speed=1.0, budgets=[50.0], starts=[1])
    with pytest.raises(InfeasibleError, match="UAV 1 cannot fly home"):
        swarmsearch.plan(inst, "gb")


def test_too_large_for_a_dense_matrix_is_refused(monkeypatch):
    from swarmsearch import instance as instance_module

    monkeypatch.setattr(instance_module, "DENSE_LIMIT", 10)
    inst = generators.grid(5, 5, 500, 500, rng=0)
    with pytest.raises(TooLargeError):
        inst.cost_matrix()


@pytest.mark.parametrize("method", HEURISTICS)
def test_reserve_keeps_part_of_each_budget(method):
    inst = generators.grid(12, 12, 1200, 1200, n_uavs=3, budget_min=6, budget_max=8, rng=2)
    plan = swarmsearch.plan(inst, method, reserve=0.3)
    assert plan.is_feasible() and plan.info["reserve"] == 0.3
    assert all(t <= 0.7 * b * (1 + 1e-9) for t, b in zip(plan.tour_times, inst.budgets))
    assert plan.coverage <= swarmsearch.plan(inst, method).coverage


@pytest.mark.parametrize("method", HEURISTICS)
def test_two_nodes_out_of_reach_stay_unvisited(method):
    """Found by the conformance test: with n = 2, 1 + ln n < 2, so CV-AX's free threshold
    B/(1 + ln n) let in a subtree whose double-tree tour (2 x 6.08 s) overflew B = 12 s."""
    inst = Instance([[0, 0], [6, 1]], source=0, speed=1.0, budgets=[12.0])
    plan = swarmsearch.plan(inst, method)
    assert independent_violations(inst, plan.tours) == []
    assert plan.tours == ((0, 0),)


# -- the namespace and the lazy registry (issue 17) ----------------------------------------------
def test_planners_is_the_subpackage_and_plan_the_front_door():
    import swarmsearch.planners as package
    from swarmsearch.planners import registry

    assert package.register is registry.register and package.get_planner is registry.get_planner
    assert swarmsearch.plan is registry.plan
    assert swarmsearch.available_planners is registry.available_planners
    for name in swarmsearch.__all__:
        assert getattr(swarmsearch, name) is not None, name
    assert list(swarmsearch.available_planners()) == [
        "cv-opt", "cv-ax", "gb", "dp", "swarm", "pyvrp", "ortools", "p1", "p2", "p3",
    ]  # fmt: skip
    with pytest.warns(DeprecationWarning, match="available_planners"):
        assert swarmsearch.planners() == swarmsearch.available_planners()


def test_a_registered_planner_comes_after_the_built_in_ones(monkeypatch):
    from swarmsearch.planners import Output, registry

    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))

    @swarmsearch.planners.register("test-idle", "every UAV stays home")
    def idle(instance, **_):
        return Output([[start, instance.source] for start in instance.starts])

    assert registry.planner_names()[-1] == "test-idle"
    assert list(swarmsearch.available_planners())[-1] == "test-idle"
    inst = swarmsearch.generators.grid(3, 3, 200, 200, rng=0)
    assert swarmsearch.plan(inst, "test-idle").coverage == 1 / inst.n


def test_importing_swarmsearch_loads_no_planner():
    import subprocess
    import sys

    code = (
        "import sys, swarmsearch\n"
        "print(sorted(m for m in sys.modules if m.startswith(('swarmsearch.planners.',"
        " 'swarmsearch.milp', 'numpy', 'numba', 'highspy', 'rustworkx', 'scipy'))))\n"
        "swarmsearch.get = swarmsearch.planners.get_planner('p3')\n"
        "print('swarmsearch.milp.planners' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.splitlines() == ["[]", "True"]
