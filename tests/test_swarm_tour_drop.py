"""The swarm planner's tour-then-drop seed (issue 19): the kernels and the seed on a ring."""

from __future__ import annotations

import numpy as np
import pytest

from reference import independent_violations
from swarmsearch import Instance
from swarmsearch.planners import _swarm_kernels as kern
from swarmsearch.planners import plan
from swarmsearch.planners import swarm as sw


def _dist(xy: np.ndarray) -> np.ndarray:
    return np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))


def _length(cost: np.ndarray, tour: np.ndarray) -> float:
    return float(cost[tour[:-1], tour[1:]].sum())


def _neighbours(cost: np.ndarray, k: int) -> np.ndarray:
    return sw._neighbours(cost, k)


def test_greedy_edge_tour_on_a_circle_is_the_circle() -> None:
    # points on a circle, numbered around it: the shortest arcs join neighbours on the
    # circle, one fragment, which is the optimal tour
    angle = 2 * np.pi * np.arange(12) / 12
    xy = np.column_stack([np.cos(angle), np.sin(angle)]) * 100
    cost = _dist(xy)
    tour = kern.greedy_edge_tour(
        cost, _neighbours(cost, 4), 0, 0, np.ones(12, dtype=bool), kern.new_clock()
    )
    assert tour.tolist() in ([0, *range(1, 12), 0], [0, *range(11, 0, -1), 0])


@pytest.mark.parametrize(("seed", "start"), [(0, 0), (1, 0), (2, 3), (3, 7), (4, 3)])
def test_greedy_edge_tour_visits_every_taken_node_once(seed: int, start: int) -> None:
    rng = np.random.default_rng(seed)
    n = 80
    xy = np.vstack([rng.normal(c, 5.0, size=(n // 4, 2)) for c in rng.uniform(0, 300, (4, 2))])
    cost = _dist(xy) * rng.uniform(1.0, 1.2, size=(n, n))  # asymmetric, like wind
    take = rng.random(n) < 0.8
    source = 0
    tour = kern.greedy_edge_tour(cost, _neighbours(cost, 5), start, source, take, kern.new_clock())
    assert tour[0] == start and tour[-1] == source
    want = set(np.flatnonzero(take).tolist()) - {start, source}
    assert sorted(tour[1:-1].tolist()) == sorted(want)


def test_drop_removes_a_far_poor_cluster_whole_and_keeps_the_near_rich_one() -> None:
    # the source at 0; R: 10 nodes of score 10 at x = 10..10.9; P: 10 nodes of score 1 at
    # x = 100..100.9; the tour 0-R-P-0 is ~201.8 long, the budget 30 lets only R stay.
    # Inside P no single node saves time (collinear), only the whole run does.
    xs = np.r_[0.0, 10 + 0.1 * np.arange(10), 100 + 0.1 * np.arange(10)]
    xy = np.column_stack([xs, np.zeros(len(xs))])
    cost = _dist(xy)
    score = np.r_[0.0, np.full(10, 10.0), np.ones(10)]
    label = np.r_[0, np.ones(10, dtype=np.int64), np.full(10, 2)].astype(np.int64)
    tour = np.r_[0, np.arange(1, 21), 0].astype(np.int64)
    cut = kern.drop_to_budget(tour, cost, score, label, 30.0, kern.new_clock())
    assert cut.tolist() == [0, *range(1, 11), 0]
    assert _length(cost, cut) <= 30.0


def test_drop_near_the_budget_cuts_the_cheap_node_not_the_whole_cluster() -> None:
    # over by 4: a lone node of score 1 saves ~5.3, a cluster run of score 3 saves ~96.
    # Per second saved the cluster is cheaper (0.03 < 0.19), but the lone node alone
    # brings the tour within budget and loses less: the saving counts up to the excess.
    xy = np.array(
        [[0.0, 0.0], [0.0, 5.0], [50.0, 0.0], [50.1, 0.0], [50.2, 0.0]]  # source, lone, run
    )
    cost = _dist(xy)
    score = np.array([0.0, 1.0, 1.0, 1.0, 1.0])
    label = np.array([0, 1, 2, 2, 2], dtype=np.int64)
    tour = np.array([0, 1, 2, 3, 4, 0], dtype=np.int64)
    full = _length(cost, tour)
    cut = kern.drop_to_budget(tour, cost, score, label, full - 4.0, kern.new_clock())
    assert cut.tolist() == [0, 2, 3, 4, 0]
    assert _length(cost, cut) <= full - 4.0


@pytest.mark.parametrize("seed", range(6))
def test_drop_keeps_the_order_the_ends_and_the_budget(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 40
    xy = rng.uniform(0, 100, size=(n, 2))
    cost = _dist(xy) * rng.uniform(1.0, 1.3, size=(n, n))  # asymmetric, like wind
    score = rng.integers(0, 10, size=n).astype(float)
    label = rng.integers(0, 5, size=n).astype(np.int64)
    tour = np.r_[0, rng.permutation(np.arange(1, n)), 0].astype(np.int64)
    budget = float(rng.uniform(0.2, 0.9)) * _length(cost, tour)
    cut = kern.drop_to_budget(tour, cost, score, label, budget, kern.new_clock())
    assert cut[0] == 0 and cut[-1] == 0
    where = {v: i for i, v in enumerate(tour[1:-1].tolist())}
    assert [where[v] for v in cut[1:-1]] == sorted(where[v] for v in cut[1:-1])
    assert _length(cost, cut) <= budget + 1e-9


def ring() -> Instance:
    """Four rich pads at the corners of a 1 km square, a poorer pad in its centre.

    The source is at the north-east pad. Pads are 8 x 8 grids of 1 m holes (64 nodes
    each; corner pads score 10 a hole, the centre one 6). The loop around the square
    through the four corner pads is ~4,000 m plus ~4 x 64 m inside them; the budget
    (4,300 s at 1 m/s) fits it and nothing more far away. Every other route leaves out
    a corner pad: out to the north-west pad, through the centre and back cannot reach
    a third corner (1,000 + 707 + 707 m + pads, and any further corner costs ~1,000 m
    more), so visiting all four corner pads (2,560; the source's own pad, whose holes
    are next to the source, included) is best: the known optimum, up to the holes of the
    centre pad, which no loop around the square can afford (its detour is > 400 m).
    """

    def pad(x: float, y: float) -> np.ndarray:
        return np.array([[x + i, y + j] for j in range(8) for i in range(8)], dtype=float)

    corners = [pad(1000.0, 1000.0), pad(0.0, 1000.0), pad(0.0, 0.0), pad(1000.0, 0.0)]
    centre = pad(500.0, 500.0)
    xy = np.vstack([[1010.0, 1010.0], *corners, centre])
    scores = np.r_[0.0, np.full(4 * 64, 10.0), np.full(64, 6.0)]
    return Instance(xy, source=0, speed=1.0, budgets=[4300.0], scores=scores)


def test_the_seed_finds_the_loop_around_the_clusters() -> None:
    inst = ring()
    assert inst.n > sw.INSERTION_SEED_NODES  # the tour-then-drop seed applies
    p = plan(inst, "swarm", rng=0, iterations=0, objective="coverage")
    assert independent_violations(inst, p.tours) == []
    assert p.score == 2560.0
    assert p.info["seed"] == "tour-drop"
