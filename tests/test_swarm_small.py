"""swarm on small instances (at most INSERTION_SEED_NODES nodes): their neighbour lists and
feasible plans where every budget is at its edge (issue 14: TOP sets 4-6)."""

from __future__ import annotations

import numpy as np
import pytest

from reference import best_score, independent_violations
from swarmsearch.instance import Instance
from swarmsearch.planners import plan
from swarmsearch.planners import swarm as sw


def uniform(n: int, uavs: int, budget: float, seed: int) -> Instance:
    """``n`` nodes uniform in a 100 m square, scores 1-30, the source in a corner."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 100, size=(n, 2))
    xy[0] = (0.0, 0.0)
    scores = rng.integers(1, 31, size=n).astype(float)
    scores[0] = 0.0
    return Instance(xy, source=0, speed=1.0, budgets=[budget] * uavs, scores=scores)


def corridor(uavs: int, slack: float) -> Instance:
    """TOP set 6's shape: a diamond of lattice nodes between a start and an end 14 m apart.

    Every UAV flies from the start (node 0) to the end (the source, the last node) with
    ``slack`` metres more than the straight line: the paths run side by side, each at its
    budget, and the nodes off the axis score more.
    """
    pts = [(0.0, -7.0)]
    pts += [(x, y) for y in range(-6, 7) for x in range(-7, 8) if 0 < abs(x) + abs(y) <= 7]
    pts.append((0.0, 7.0))
    xy = np.array(pts)
    scores = 6.0 * np.abs(xy[:, 0]) + 6.0
    scores[0] = scores[-1] = 0.0
    n = len(xy)
    return Instance(
        xy, source=n - 1, speed=1.0, budgets=[14.0 + slack] * uavs, scores=scores,
        starts=[0] * uavs,
    )  # fmt: skip


def tiny_corridor() -> Instance:
    """Eight nodes between a start and an end, two UAVs with 1.5 m of slack each."""
    xy = np.array(
        [[0, -3], [-1, -2], [1, -1], [-1, 0], [1, 0], [0, 1], [-1, 2], [1, 2], [0.5, -2], [0, 3]],
        dtype=float,
    )
    scores = np.array([0, 5, 7, 3, 9, 2, 6, 4, 8, 0], dtype=float)
    return Instance(xy, source=9, speed=1.0, budgets=[7.5, 7.5], scores=scores, starts=[0, 0])


def test_small_instances_list_their_nearest_nodes_by_round_trip() -> None:
    inst = uniform(150, 3, 200.0, 0)
    weights = sw._node_weights(inst, every_node=False)
    ctx = sw._context(inst, weights, np.array(inst.budgets))
    nb = ctx.pb[2]
    assert sw._neighbour_count(inst, weights) == min(sw.SMALL_NEIGHBOURS, inst.n - 1)
    d = np.hypot(*(inst.coords[:, None, :] - inst.coords[None]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    for v in range(inst.n):
        row = nb[v, : sw.SMALL_NEIGHBOURS]  # bridges (clustered fields) come after
        assert v not in row.tolist()
        assert np.allclose(d[v, row], np.sort(d[v])[: sw.SMALL_NEIGHBOURS])


def _check(inst: Instance, tours: list[list[int]]) -> None:
    """Ends, budgets (re-computed independently) and no node visited twice."""
    assert independent_violations(inst, tours) == []
    assert all(t[0] == inst.starts[k] and t[-1] == inst.source for k, t in enumerate(tours))
    inner = [v for t in tours for v in t[1:-1]]
    assert len(inner) == len(set(inner))
    assert not set(inner) & {inst.source, *inst.starts}


@pytest.mark.parametrize(
    ("case", "seed"),
    [("uniform-2", 0), ("uniform-4", 1), ("corridor-4", 2), ("corridor-3", 3)],
)
def test_plans_on_small_instances_at_their_budgets_are_feasible(case: str, seed: int) -> None:
    if case.startswith("uniform"):
        uavs = int(case[-1])
        inst = uniform(100, uavs, 400.0 / uavs, seed)
    else:
        inst = corridor(int(case[-1]), 2.2)
    gb = plan(inst, "gb").score
    for objective in ("coverage", "latency"):
        p = plan(inst, "swarm", rng=seed, iterations=150, objective=objective)
        _check(inst, p.tours)
        assert p.is_feasible(), p.violations()
        assert p.score >= gb - 1e-9


def test_swarm_reaches_the_brute_force_optimum_between_a_start_and_an_end() -> None:
    inst = tiny_corridor()
    best = best_score(inst)
    assert best > plan(inst, "gb").score  # not a trivial instance
    p = plan(inst, "swarm", rng=0, iterations=100, objective="coverage")
    _check(inst, p.tours)
    assert p.score == pytest.approx(best)
