"""The swarm planner's search kernels against plain references (issue 14, search strength)."""

from __future__ import annotations

import numpy as np
import pytest

from swarmsearch import Instance
from swarmsearch.planners import _swarm_kernels as kern
from swarmsearch.planners import swarm as sw


def field(seed: int, n: int = 250, n_uavs: int = 3, wind: bool = False) -> Instance:
    """``n`` random nodes (more than the neighbour lists hold), scores 1-9, tight budgets."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 1000, size=(n, 2))
    scores = rng.integers(1, 10, size=n).astype(float)
    extra = {"wind": [2.0, -1.0], "waypoint_time": 1.5} if wind else {}
    return Instance(
        xy, source=0, speed=10.0, budgets=[400.0 + 100 * k for k in range(n_uavs)],
        scores=scores, **extra,
    )  # fmt: skip


def greedy_reference(ctx: sw._Context, st: sw.State, eps: float, alpha: float, lat: float) -> int:
    """Insert the best node by ``score ** alpha`` per added cost, re-pricing every node."""
    score = ctx.pb[3]
    count = 0
    while True:
        best = (-1.0, -1, -1, -1)
        for u in range(len(score)):
            if st[4][u] != -1 or score[u] <= 0:
                continue
            d, k, p = kern.best_insertion(st, ctx.pb, u, lat)
            if k >= 0:
                r = score[u] ** alpha / (max(d, 0.0) + eps)
                if r > best[0]:
                    best = (r, u, k, p)
        if best[1] < 0:
            return count
        kern._insert_node(st, ctx.pb, best[2], best[3], best[1])
        count += 1


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("lat", [0.0, 0.01])
def test_cached_insertion_is_the_plain_greedy(seed: int, lat: float) -> None:
    """Without noise, recreate with cached insertions inserts exactly the nodes, at exactly
    the places, of a greedy that re-prices every node after every insertion; and after it
    no unvisited node fits anywhere next to a neighbour."""
    inst = field(seed, n_uavs=1 + seed % 3, wind=seed % 2 == 1)
    ctx = sw._context(inst, sw._node_weights(inst, every_node=False), np.array(inst.budgets))
    rng = np.random.default_rng(seed)
    tours = sw._empty_tours(inst)
    if seed >= 3:  # start from partial tours: a greedy plan with random nodes taken out
        full = sw._state(ctx, tours)
        kern.insert_all(full, ctx.pb, 0.0, ctx.params[3])
        for v in rng.permutation(np.flatnonzero(full[4] >= 0))[:8]:
            kern._remove_span(full, ctx.pb, full[4][v], full[5][v], full[5][v])
        tours = sw._tours(full)
    ours, ref = sw._state(ctx, tours), sw._state(ctx, tours)
    alpha = 1.0 + seed / 5
    got = kern.insert_all(ours, ctx.pb, 0.0, ctx.params[3], alpha, lat)
    want = greedy_reference(ctx, ref, ctx.params[3], alpha, lat)
    assert got == want > 0
    assert sw._tours(ours) == sw._tours(ref)
    for u in np.flatnonzero(ours[4] == -1):
        assert kern.best_insertion(ours, ctx.pb, int(u), lat)[1] < 0
    for k in range(inst.n_uavs):
        assert ours[2][k] <= inst.budgets[k]


def repair_reference(inst: Instance, tours: list[list[int]]) -> list[list[int]]:
    """Drop, from each tour over budget, the node of least score per second saved, until
    it fits (plain Python on the instance's own costs)."""
    out = []
    for k, tour in enumerate(tours):
        cost = inst.cost_matrix(k)
        tour = list(tour)
        while len(tour) > 2 and cost[tour[:-1], tour[1:]].sum() > inst.budgets[k]:
            ratios = [
                inst.scores[tour[p]]
                / (max(cost[tour[p - 1], tour[p]] + cost[tour[p], tour[p + 1]]
                       - cost[tour[p - 1], tour[p + 1]], 0.0) + 1e-9)
                for p in range(1, len(tour) - 1)
            ]  # fmt: skip
            del tour[1 + int(np.argmin(ratios))]
        out.append(tour)
    return out


@pytest.mark.parametrize("seed", range(6))
def test_repair_drops_the_worst_nodes_until_every_tour_fits(seed: int) -> None:
    """Tours filled with budgets 30 % too large come back within the true budgets, by the
    same removals as a plain greedy; the tours that fitted are left alone."""
    inst = field(seed, n_uavs=1 + seed % 3, wind=seed % 2 == 1)
    weights = sw._node_weights(inst, every_node=False)
    big = sw._context(inst, weights, 1.3 * np.array(inst.budgets))
    st = sw._state(big, sw._empty_tours(inst))
    kern.insert_all(st, big.pb, 0.0, big.params[3])
    if inst.n_uavs > 1:  # one tour within its true budget: it must stay as it is
        kern._remove_span(st, big.pb, 0, 1, st[1][0] - 2)
        kern._insert_node(st, big.pb, 0, 1, int(np.flatnonzero(st[4] == -1)[0]))
    overfull = sw._tours(st)
    ctx = sw._context(inst, weights, np.array(inst.budgets))
    st = sw._state(ctx, overfull)
    assert any(st[2][k] > inst.budgets[k] for k in range(inst.n_uavs))
    dropped = kern.repair(st, ctx.pb)
    assert sw._tours(st) == repair_reference(inst, overfull)
    assert dropped == sum(len(a) - len(b) for a, b in zip(overfull, sw._tours(st), strict=True))
    assert all(st[2][k] <= inst.budgets[k] for k in range(inst.n_uavs))
    if inst.n_uavs > 1:
        assert sw._tours(st)[0] == overfull[0]


def brute_force_orienteering(inst: Instance) -> float:
    """Best score of one UAV's tour from the source back to it, over every node order."""
    import itertools

    cost = inst.cost_matrix(0)
    others = [v for v in range(inst.n) if v != inst.source]
    best = 0.0
    for r in range(1, len(others) + 1):
        for subset in itertools.combinations(others, r):
            gain = sum(inst.scores[v] for v in subset)
            if gain <= best:
                continue
            for order in itertools.permutations(subset):
                tour = [inst.source, *order, inst.source]
                if cost[tour[:-1], tour[1:]].sum() <= inst.budgets[0]:
                    best = gain
                    break
    return best


def test_exchange_takes_two_nodes_for_one_where_no_other_move_applies() -> None:
    """One UAV flies to a far node A (score 3) with no time to spare; B and C (score 2
    each) near the source fit together in place of A, neither fits beside A and neither
    replaces A (it scores less). Only the 2-for-1 exchange reaches the optimum (brute
    force: 4)."""
    xy = np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 45.0], [0.0, -45.0], [900.0, 900.0]])
    inst = Instance(xy, source=0, speed=10.0, budgets=[20.0], scores=[0, 3, 2, 2, 1])
    assert brute_force_orienteering(inst) == 4.0
    ctx = sw._context(inst, sw._node_weights(inst, every_node=False), np.array(inst.budgets))
    st = sw._state(ctx, [[0, 1, 0]])
    kern.mark_all(ctx.pb)
    assert kern.insert_all(st, ctx.pb, 0.0, ctx.params[3]) == 0
    assert kern.replace_pass(st, ctx.pb) == 0
    assert kern.local_search(st, ctx.pb, ctx.buf, ctx.params[3], 50) == 0
    assert sw._tours(st) == [[0, 1, 0]]
    assert kern.exchange_pass(st, ctx.pb, kern.EXCHANGE_IN, kern.EXCHANGE_OUT) == 1
    assert sorted(sw._tours(st)[0][1:-1]) == [2, 3]
    assert kern.score_of(st, ctx.pb) == 4.0
    assert st[2][0] <= inst.budgets[0]
    # and the local search with the exchange gets there by itself
    st = sw._state(ctx, [[0, 1, 0]])
    kern.mark_all(ctx.pb)
    kern.local_search(st, ctx.pb, ctx.buf, ctx.params[3], 50, False, True)
    assert kern.score_of(st, ctx.pb) == 4.0


def exchange_checked(seed: int) -> int:
    """From a local optimum of the other moves (random fields, 1-3 UAVs of different
    budgets, wind on odd seeds, unit scores on even ones), each exchange drops one node
    and adds two to the same tour, gains score, and every tour stays within its budget in
    the instance's own costs; the state's bookkeeping matches the tours."""
    inst = field(seed, n_uavs=1 + seed % 3, wind=seed % 2 == 1)
    weights = sw._node_weights(inst, every_node=seed % 2 == 0)
    ctx = sw._context(inst, weights, np.array(inst.budgets))
    applied = 0
    rng = np.random.default_rng(seed)
    for trial in range(6):
        # local optima of the other moves: greedy tours, then some random nodes taken out
        # and the greedy again (no noise: the kernels' random state is not seeded here)
        st = sw._state(ctx, sw._empty_tours(inst))
        kern.insert_all(st, ctx.pb, 0.0, ctx.params[3], 1.0 + trial / 5)
        for v in rng.permutation(np.flatnonzero(st[4] >= 0))[: 6 * trial]:
            kern._remove_span(st, ctx.pb, st[4][v], st[5][v], st[5][v])
        kern.insert_all(st, ctx.pb, 0.0, ctx.params[3], 1.0 + trial / 5)
        kern.mark_all(ctx.pb)
        kern.local_search(st, ctx.pb, ctx.buf, ctx.params[3], 50)
        before = sw._tours(st)
        score0 = kern.score_of(st, ctx.pb)
        count = kern.exchange_pass(st, ctx.pb, kern.EXCHANGE_IN, kern.EXCHANGE_OUT)
        after = sw._tours(st)
        applied += count
        changed = 0
        for k in range(inst.n_uavs):
            cost = inst.cost_matrix(k)
            tour = after[k]
            assert tour[0] == inst.starts[k] and tour[-1] == inst.source
            assert cost[tour[:-1], tour[1:]].sum() <= inst.budgets[k] + 1e-9
            assert st[2][k] == pytest.approx(cost[tour[:-1], tour[1:]].sum(), abs=1e-6)
            old, new = set(before[k][1:-1]), set(tour[1:-1])
            if old != new:
                changed += 1
                assert len(old - new) == 1 and len(new - old) == 2
                gained = sum(weights[v] for v in new - old) - sum(weights[v] for v in old - new)
                assert gained > 0
                assert all(st[4][v] == -1 for v in old - new)
                assert all(v not in set().union(*map(set, before)) for v in new - old)
        assert changed == count
        visited = [v for tour in after for v in tour[1:-1]]
        assert len(visited) == len(set(visited))
        for v in visited:
            k = st[4][v]
            assert after[k][st[5][v]] == v
        assert (kern.score_of(st, ctx.pb) > score0) == (count > 0)
        assert kern.score_of(st, ctx.pb) == pytest.approx(sum(weights[v] for v in visited))
    return applied


@pytest.mark.parametrize("seed", range(8))
def test_exchange_gains_score_and_keeps_every_tour_within_its_budget(seed: int) -> None:
    """The invariants of :func:`exchange_checked` hold on every seed."""
    exchange_checked(seed)


def test_exchange_applies_at_tight_budgets_with_unit_scores() -> None:
    """Unit scores at tight budgets: the other moves leave exchanges to make."""
    assert sum(exchange_checked(seed) for seed in (0, 2, 4, 6)) > 0
