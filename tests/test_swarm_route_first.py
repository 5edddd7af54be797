"""The swarm planner's route-first seed (issue 14): the split of a giant tour into runs."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from bench_hard import make_instance
from reference import independent_violations
from swarmsearch.planners import _swarm_kernels as kern
from swarmsearch.planners import plan
from swarmsearch.planners import swarm as sw


def _run_time(cost: np.ndarray, source: int, run: list[int]) -> float:
    """Time of flying ``run`` from ``source`` and back (0 for no run)."""
    if not run:
        return 0.0
    path = [source, *run, source]
    return float(sum(cost[a, b] for a, b in itertools.pairwise(path)))


def _brute_force(inner, cost, cls, budgets, score, source) -> float:
    """Most score of disjoint runs of ``inner`` in order, UAV k flying the k-th (or none)."""
    m = len(inner)

    def best(k: int, start: int) -> float:
        if k == len(budgets):
            return 0.0
        out = best(k + 1, start)  # UAV k flies nothing
        for i in range(start, m):
            for j in range(i + 1, m + 1):
                run = [int(v) for v in inner[i:j]]
                if _run_time(cost[cls[k]], source, run) <= budgets[k]:
                    out = max(out, float(score[run].sum()) + best(k + 1, j))
        return out

    return best(0, 0)


@pytest.mark.parametrize("metric", [True, False])
@pytest.mark.parametrize("seed", range(8))
def test_split_runs_is_the_best_choice_of_runs(seed: int, metric: bool) -> None:
    rng = np.random.default_rng(seed)
    n = 11
    xy = rng.uniform(0, 100, size=(n, 2))
    dist = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    if not metric:
        # arbitrary costs: a run ending early can let the next one start where it is
        # cheap to reach (with a metric the longest run from each start would do)
        dist = rng.uniform(5, 80, size=(n, n))
    # two UAV classes, asymmetric legs (like wind)
    cost = np.stack([dist * rng.uniform(1.0, 1.3, size=(n, n)), 1.5 * dist])
    n_uavs = 2 + seed % 2
    cls = rng.integers(0, 2, size=n_uavs).astype(np.int64)
    budgets = rng.uniform(60, 220, size=n_uavs)
    score = rng.integers(0, 6, size=n).astype(float)
    score[0] = 0.0
    inner = rng.permutation(np.arange(1, n)).astype(np.int64)
    lo, hi = kern.split_runs(inner, cost, cls, budgets, score, 0, kern.new_clock())
    got = 0.0
    for k in range(n_uavs):
        assert 0 <= lo[k] <= hi[k] <= len(inner)
        if k:
            assert lo[k] >= hi[k - 1]  # disjoint, in order
        run = [int(v) for v in inner[lo[k] : hi[k]]]
        assert _run_time(cost[cls[k]], 0, run) <= budgets[k] + 1e-9
        got += float(score[run].sum())
    assert got == pytest.approx(_brute_force(inner, cost, cls, budgets, score, 0))


def test_split_runs_ends_a_run_early_where_the_next_one_gains_more() -> None:
    # source 0, tour order 1 2 3 4; UAV 1 (budget 4) can fly 1-2 (3 s) or 2-3-4 (4 s) but
    # not 1-2-3; UAV 2 (budget 10, its own class: node 1 is 9 s out) 2-3-4 (4 s), but not
    # 1-2, and from 3 or 4 only 4 alone (node 3 is 9 s out, 5 s back). The longest run
    # from each start gives 3 nodes (1-2 then 4, or 2-3-4 alone); the best is 1, then
    # 2-3-4 (4 nodes): UAV 1's run ends before it must.
    cost = np.full((2, 5, 5), 50.0)
    for (a, b), t in {
        (0, 1): 1, (1, 0): 1, (1, 2): 1, (2, 0): 1, (2, 3): 1, (3, 0): 5, (3, 4): 1,
        (4, 0): 1, (0, 2): 1, (0, 3): 9, (0, 4): 9,
    }.items():  # fmt: skip
        cost[:, a, b] = t
    cost[1, 0, 1] = 9.0
    inner = np.array([1, 2, 3, 4], dtype=np.int64)
    score = np.r_[0.0, np.ones(4)]
    budgets = np.array([4.0, 10.0])
    cls = np.array([0, 1], dtype=np.int64)
    lo, hi = kern.split_runs(inner, cost, cls, budgets, score, 0, kern.new_clock())
    assert _brute_force(inner, cost, cls, budgets, score, 0) == 4.0
    assert (lo.tolist(), hi.tolist()) == ([0, 1], [1, 4])


def test_split_runs_stops_at_a_past_deadline() -> None:
    inner = np.arange(1, 400, dtype=np.int64)
    cost = np.ones((1, 400, 400))
    lo, hi = kern.split_runs(
        inner, cost, np.zeros(2, dtype=np.int64), np.full(2, 50.0), np.ones(400), 0,
        kern.new_clock(-1.0),
    )  # fmt: skip
    assert len(lo) == 0 and len(hi) == 0


def _field():
    # 600 Gaussian nodes in clusters, 3 UAVs from the source, ~75 % coverage
    return make_instance("gauss", 3, 0.7, 313)


def test_route_first_tours_are_feasible_runs_of_the_giant_tour() -> None:
    inst = _field()
    ctx = sw._setup(inst, sw._node_weights(inst, every_node=False), np.array(inst.budgets), None)
    assert ctx is not None
    giant = sw._giant_tour(ctx, None)
    tours = sw._route_first(ctx, None)
    assert giant is not None and tours is not None
    assert independent_violations(inst, tours) == []
    order = {int(v): i for i, v in enumerate(giant[1:-1])}
    seen: list[int] = []
    for tour in tours:
        places = [order[v] for v in tour[1:-1]]
        if places:
            assert places == list(range(places[0], places[0] + len(places)))
        seen += tour[1:-1]
    assert len(seen) == len(set(seen)) > 0


def test_the_seed_is_taken_when_clearly_ahead(monkeypatch: pytest.MonkeyPatch) -> None:
    # on this field the search from GB/DP fell into the poorer of two arrangements of the
    # clusters (~425-460 nodes @300 iterations against ~525 from this seed)
    inst = _field()
    with_seed = plan(inst, "swarm", rng=0, iterations=0, objective="coverage")
    monkeypatch.setattr(sw, "ROUTE_FIRST_NODES", 0)
    without = plan(inst, "swarm", rng=0, iterations=0, objective="coverage")
    assert with_seed.info["seed"] == "route-first" and without.info["seed"] != "route-first"
    assert independent_violations(inst, with_seed.tours) == []
    assert with_seed.score > (1.0 + sw.ROUTE_FIRST_MARGIN) * without.score
