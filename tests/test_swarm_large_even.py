"""swarm on large fields of equal scores: their neighbour lists and the restart kick (issue 14)."""

from __future__ import annotations

import numpy as np
import pytest

from reference import independent_violations
from swarmsearch.instance import Instance
from swarmsearch.planners import plan
from swarmsearch.planners import swarm as sw


def field(n: int, scores: np.ndarray | None = None, uavs: int = 3) -> Instance:
    """``n`` nodes uniform in a 2 km square, the source among them (not off a corner)."""
    rng = np.random.default_rng(n)
    xy = rng.uniform(0, 2000, size=(n, 2))
    xy[0] = (1000.0, 1000.0)
    return Instance(xy, source=0, speed=10.0, budgets=[600.0] * uavs, scores=scores)


def _context(inst: Instance) -> sw._Context:
    weights = sw._node_weights(inst, every_node=False)
    return sw._context(inst, weights, np.array(inst.budgets))


def test_equal_scores_above_the_threshold_get_short_lists_and_the_kick():
    inst = field(sw.KICK_NODES + 1)
    ctx = _context(inst)
    label = ctx.pb[9]
    # the field is one cluster (the source inside it): no cluster confines the lists,
    # so before the change the restart kick (params[19] > 0) was off here
    assert not sw._confined(label, sw.NEIGHBOURS)
    assert ctx.pb[2].shape[1] == sw.LARGE_NEIGHBOURS
    assert ctx.params[19] > 0 and ctx.params[24] > 0  # cluster moves, and the kick
    # every node's list holds its nearest other nodes (by distance), nearest first
    d = np.hypot(*(inst.coords[:, None, :] - inst.coords[None]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    for v in (0, 17, inst.n - 1):
        assert np.allclose(d[v, ctx.pb[2][v]], np.sort(d[v])[: sw.LARGE_NEIGHBOURS])


@pytest.mark.parametrize("case", ["small", "weighted"])
def test_small_or_weighted_fields_keep_the_search_they_had(case):
    n = sw.KICK_NODES if case == "small" else sw.KICK_NODES + 1
    scores = None
    if case == "weighted":
        scores = np.random.default_rng(1).integers(1, 10, size=n).astype(float)
        scores[0] = 0.0
    ctx = _context(field(n, scores))
    assert not sw._confined(ctx.pb[9], sw.NEIGHBOURS)
    assert ctx.pb[2].shape[1] == sw.NEIGHBOURS and ctx.params[19] == 0.0
    # the restart is a kick with equal scores at every size, not with unequal ones
    assert ctx.params[24] == (1.0 if case == "small" else 0.0)
    assert ctx.params[8] == sw.RESTART[case == "weighted"]


@pytest.mark.parametrize("n", [300, sw.KICK_NODES + 200])
def test_plans_on_an_even_field_are_feasible_through_restarts(monkeypatch, n):
    # restarts after 5 iterations without a new best: the kick runs many times in 40
    monkeypatch.setattr(sw, "RESTART", (5, 5))
    inst = field(n, uavs=2)
    gb = plan(inst, "gb")
    for objective in ("coverage", "latency"):
        p = plan(inst, "swarm", rng=3, iterations=40, objective=objective)
        assert independent_violations(inst, p.tours) == []
        assert p.is_feasible(), p.violations()
        assert p.score >= gb.score - 1e-9
