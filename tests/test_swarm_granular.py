"""swarm above GRANULAR_NODES: granular candidate sets and the faster set-up (issue 14)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from reference import independent_violations
from swarmsearch import instance as instance_module
from swarmsearch.instance import Instance
from swarmsearch.planners import _swarm_kernels as kern
from swarmsearch.planners import plan
from swarmsearch.planners import swarm as sw


def field(n: int, seed: int, uavs: int = 3, budget: float = 600.0, hubs: bool = False) -> Instance:
    """``n`` uniform nodes in a 2 km square, the source off a corner (its own cluster; with
    ``hubs``, with three nodes next to it: the nearest of them is every node's bridge)."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 2000, size=(n, 2))
    xy[0] = (-100.0, -100.0)
    if hubs:
        xy[1:4] = [(-90.0, -100.0), (-100.0, -85.0), (-92.0, -92.0)]
    return Instance(xy, source=0, speed=10.0, budgets=[budget] * uavs)


def _context(inst: Instance) -> sw._Context:
    weights = sw._node_weights(inst, every_node=False)
    return sw._context(inst, weights, np.array(inst.budgets))


def _local_optimum(ctx: sw._Context) -> sw.State:
    gb = plan(ctx.instance, "gb")
    st = sw._state(ctx, [list(t) for t in gb.tours])
    sw._settle(ctx, st, None)
    return st


def _fits_somewhere(ctx: sw._Context, st: sw.State, u: int) -> bool:
    """Whether unvisited ``u`` fits next to one of its neighbours that is a visit, or at a
    tour's first or last place (next to the source), recomputed here from the tours and
    the instance's matrix: every insertion the full scan could make."""
    cost = ctx.instance.cost_matrix()
    for k, tour in enumerate(sw._tours(st)):
        if len(tour) < 3:
            continue
        spent = sum(cost[a, b] for a, b in itertools.pairwise(tour))
        places = {1, len(tour) - 1}
        for w in ctx.pb[2][u]:
            if w in tour[1:-1]:
                p = tour.index(w)
                places |= {p, p + 1}
        for q in places:
            a, b = tour[q - 1], tour[q]
            if spent + cost[a, u] + cost[u, b] - cost[a, b] <= ctx.budgets[k]:
                return True
    return False


def _ruin(st: sw.State, pb: tuple, seed: int, size: int) -> None:
    """Remove a string of up to ``size`` visits from a random tour (numpy's generator: the
    kernels' own random state cannot be seeded from here)."""
    rng = np.random.default_rng(seed)
    k = int(rng.integers(0, len(st[1])))
    inner = int(st[1][k]) - 2
    lo = int(rng.integers(1, max(2, inner - size + 2)))
    kern._remove_span(st, pb, k, lo, min(inner, lo + size - 1))


@pytest.mark.parametrize(("seed", "hubs"), [(0, False), (1, False), (2, True), (3, True)])
def test_the_candidates_hold_every_node_that_fits_after_a_ruin(monkeypatch, seed, hubs):
    monkeypatch.setattr(sw, "GRANULAR_NODES", 0)
    ctx = _context(field(300, seed, budget=500.0, hubs=hubs))
    listed = np.flatnonzero(ctx.pb[17] >= 0)
    assert bool(set(listed.tolist()) - {0}) == hubs  # a hub other than the source
    st = _local_optimum(ctx)
    pb = ctx.pb
    kern.clear_changes(pb)  # st is a local optimum: no unvisited node fits
    _ruin(st, pb, seed, 30)
    nodes, m = kern.candidates(st, pb, kern.INS, pb[13][kern.INS], True)
    kern.release(pb, nodes, m)
    found = set(nodes[:m].tolist())
    assert (pb[15] == -1).all()
    free = np.flatnonzero(st[4] == -1).tolist()
    fits = [u for u in free if _fits_somewhere(ctx, st, u)]
    assert fits, "the ruin should make room"
    assert set(fits) <= found
    # and they are few: the nodes next to the ruined tours, not every unvisited node
    assert m < len(free)
    changed = np.flatnonzero(pb[13][kern.INS]).tolist()
    assert 0 < len(changed) < len(st[1]) or m < len(free)


@pytest.mark.parametrize("seed", [3, 4])
def test_a_granular_recreate_is_the_full_one_where_the_lists_hold_every_node(seed):
    # 50 nodes: lists of 49, every node neighbours every other; the same state, the same
    # ruin, insertion without noise: the same insertions with and without candidate sets
    inst = field(50, seed, uavs=2, budget=400.0)
    full = _context(inst)
    start = _local_optimum(full)
    rptr, ridx = sw._reverse_lists(full.pb[2], True)
    granular = sw._context(inst, full.weights, full.budgets, full)
    granular.pb = (*granular.pb[:11], rptr, ridx, *granular.pb[13:])
    results = []
    for ctx in (full, granular):
        st = sw._copy(start)
        kern.clear_changes(ctx.pb)
        _ruin(st, ctx.pb, seed, 12)
        kern.arm(ctx.pb[10], None)
        added = kern.insert_all(st, ctx.pb, 0.0, ctx.params[3], 1.0, 0.0)
        kern.mark_all(ctx.pb)
        replaced = kern.replace_pass(st, ctx.pb)
        results.append((sw._tours(st), added, replaced))
    assert results[0] == results[1]
    assert results[0][1] > 0


def test_the_reverse_lists_invert_the_neighbour_lists():
    nb = np.array([[1, 2], [2, 0], [0, 0], [2, 1]])
    rptr, ridx = sw._reverse_lists(nb, True)
    for v in range(4):
        assert sorted(ridx[rptr[v] : rptr[v + 1]].tolist()) == sorted(
            u for u in range(4) for w in nb[u] if w == v
        )
    assert sw._reverse_lists(nb, False)[0].size == 0


@pytest.mark.parametrize("objective", ["coverage", "latency"])
def test_plans_above_the_threshold_are_feasible(objective):
    inst = field(sw.GRANULAR_NODES + 200, 5, uavs=3, budget=700.0)
    gb = plan(inst, "gb")
    p = plan(inst, "swarm", rng=0, iterations=60, objective=objective)
    tours = [list(t) for t in p.tours]
    assert not independent_violations(inst, tours)
    for t in tours:
        assert t[0] == inst.source and t[-1] == inst.source
    inner = [v for t in tours for v in t[1:-1]]
    assert len(inner) == len(set(inner)) and inst.source not in inner
    assert p.score >= gb.score


def test_the_still_air_matrix_is_numpys_to_the_bit(monkeypatch):
    inst = field(instance_module.FAST_MATRIX_NODES + 5, 6)
    assert inst.still_air_matrix
    fast = inst.replace().cost_matrix()
    monkeypatch.setattr(instance_module, "FAST_MATRIX_NODES", 10**9)
    slow = inst.replace()
    assert not slow.still_air_matrix
    assert np.array_equal(fast, slow.cost_matrix())
    # with waypoint overheads too
    monkeypatch.setattr(instance_module, "FAST_MATRIX_NODES", 1000)
    timed = inst.replace(waypoint_time=2.0)
    fast = timed.cost_matrix()
    monkeypatch.setattr(instance_module, "FAST_MATRIX_NODES", 10**9)
    assert np.array_equal(fast, timed.replace().cost_matrix())


def test_wind_keeps_numpys_matrix():
    inst = field(instance_module.FAST_MATRIX_NODES + 5, 7).replace(wind=(3.0, 1.0))
    assert not inst.still_air_matrix
    c = inst.cost_matrix()
    assert c[1, 2] != c[2, 1]


def test_the_numba_neighbour_lists_are_numpys(monkeypatch):
    inst = field(1500, 8)
    near = inst.cost_matrix()
    fast = sw._neighbours(near, 20)
    monkeypatch.setattr(sw, "GRANULAR_NODES", 10**9)
    assert np.array_equal(fast, sw._neighbours(near, 20))


def _bridges_by_hand(near: np.ndarray, label: np.ndarray, count: int) -> np.ndarray:
    """Each node's nearest node in each of its ``count`` nearest other clusters (slowly)."""
    n, n_lab = len(near), int(label.max()) + 1
    take = min(count, n_lab - 1)
    out = np.empty((n, count), dtype=np.int64)
    for i in range(n):
        best = []
        for c in range(n_lab):
            if c == label[i]:
                continue
            members = np.flatnonzero(label == c)
            j = members[int(np.argmin(near[i, members]))]
            best.append((near[i, j], c, j))
        best.sort()
        row = [j for _, _, j in best[:take]]
        out[i] = row + [row[-1]] * (count - take)
    return out


@pytest.mark.parametrize(("n", "clusters"), [(120, 2), (200, 7), (300, 25)])
def test_the_bridges_are_the_nearest_nodes_of_the_nearest_clusters(n, clusters):
    rng = np.random.default_rng(n)
    xy = rng.integers(0, 20, size=(n, 2)).astype(float)  # a grid: ties everywhere
    near = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
    label = rng.integers(0, clusters, size=n)
    label[:clusters] = np.arange(clusters)
    assert np.array_equal(sw._bridges(near, label, sw.BRIDGES), _bridges_by_hand(near, label, 6))
