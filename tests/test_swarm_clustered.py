"""The swarm planner on clustered fields (issue 19): feasible plans, and the cluster move."""

from __future__ import annotations

import numpy as np
import pytest

from reference import independent_violations
from swarmsearch import Instance
from swarmsearch.planners import plan
from swarmsearch.planners import swarm as sw


def clustered(n_uavs: int, seed: int, wind: bool = False) -> Instance:
    """~400 nodes in Gaussian clusters of varied size and spread, scores 1-100."""
    rng = np.random.default_rng(seed)
    sizes = rng.integers(20, 100, size=7)
    centres = rng.uniform(0, 6000, size=(len(sizes), 2))
    spread = rng.uniform(10, 120, size=len(sizes))
    field = np.concatenate(
        [rng.normal(centres[c], spread[c], size=(sizes[c], 2)) for c in range(len(sizes))]
    )
    xy = np.vstack([[0.0, 0.0], field])
    scores = rng.integers(1, 101, size=len(xy)).astype(float)
    scores[0] = 0
    extra = {"wind": [3.0, 1.0]} if wind else {}
    budget = 0.4 * 2 * 6000 * 1.5 / 10.0 / n_uavs
    return Instance(xy, source=0, speed=10.0, budgets=[budget] * n_uavs, scores=scores, **extra)


@pytest.mark.parametrize(("n_uavs", "seed", "wind"), [(1, 0, False), (2, 1, False), (2, 2, True)])
def test_plans_on_clustered_fields_are_feasible(n_uavs: int, seed: int, wind: bool) -> None:
    inst = clustered(n_uavs, seed, wind)
    assert sw._confined(*_labels(inst))  # the cluster move is on
    for objective in ("coverage", "latency"):
        p = plan(inst, "swarm", rng=seed, iterations=30, objective=objective)
        assert independent_violations(inst, p.tours) == []
        assert all(t[0] == inst.starts[k] and t[-1] == inst.source for k, t in enumerate(p.tours))
        assert p.is_feasible(), p.violations()
        assert p.score >= plan(inst, "gb").score - 1e-9
    again = plan(inst, "swarm", rng=seed, iterations=30, objective="coverage")
    assert again.tours == plan(inst, "swarm", rng=seed, iterations=30, objective="coverage").tours


def _labels(inst: Instance) -> tuple[np.ndarray, int]:
    weights = sw._node_weights(inst, every_node=False)
    ctx = sw._context(inst, weights, np.array(inst.budgets))
    return ctx.pb[9], sw._neighbour_count(inst, weights)


def three_clusters() -> Instance:
    """A rich cluster by the source, a poor one near it, a rich one far away.

    On 1 m grids: C, 40 nodes of score 10, 50 m east of the source; A, 80 nodes of score
    1, 100 m north; B, 80 nodes of score 10, 300 m south. A tour that reaches both A and
    B flies at least 2 * 100 + 2 * 300 = 800 s, the budget, plus its arcs inside them: so
    no plan visits nodes of both, and C and all of B (1,200) beat C and all of A (480).
    (A plan scoring 1,200 exists: the test finds one and checks it.) Every node's 60
    nearest neighbours lie in its own cluster, so no move along the neighbour lists enters
    B from a tour through C and A; and a tour of 120 nodes is too long for the whole-tour
    ruin.
    """

    def grid(w: int, h: int, x: float, y: float) -> np.ndarray:
        return np.array([[x + i, y + j] for j in range(h) for i in range(w)], dtype=float)

    c, a, b = grid(8, 5, 50.0, -2.0), grid(10, 8, -4.5, 100.0), grid(10, 8, -4.5, -307.0)
    xy = np.vstack([[0.0, 0.0], c, a, b])
    scores = np.r_[0.0, np.full(len(c), 10.0), np.ones(len(a)), np.full(len(b), 10.0)]
    return Instance(xy, source=0, speed=1.0, budgets=[800.0], scores=scores)


def test_the_cluster_move_trades_a_poor_cluster_for_a_rich_one() -> None:
    inst = three_clusters()
    labels, k = _labels(inst)
    assert len(set(labels.tolist())) == 4 and sw._confined(labels, k)
    p = plan(inst, "swarm", rng=0, iterations=200, objective="coverage")
    assert independent_violations(inst, p.tours) == []
    assert p.score == 1200
