"""swarm with fractional scores (probabilities): the phases end when their target is met."""

from __future__ import annotations

import numpy as np
import pytest

from reference import covering_budgets
from swarmsearch import generators
from swarmsearch.planners import plan


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_latency_objective_leaves_its_coverage_search_once_everything_is_covered(seed):
    # scores summing to 1, as probabilities do: the kernels' sum of the visited scores and
    # the target differ in the last bits, and an exact comparison kept the coverage search
    # going until the end, so the latency search never ran under a time limit
    inst = generators.random(60, 1000.0, 1000.0, n_uavs=2, rng=seed)
    scores = np.random.default_rng(seed).uniform(0.1, 1.0, size=inst.n)
    scores[inst.source] = 0.0
    inst = inst.replace(scores=scores / scores.sum())
    inst = inst.replace(budgets=covering_budgets(inst))  # either UAV alone covers everything
    p = plan(inst, "swarm", rng=0, objective="latency", iterations=40)
    assert p.is_feasible() and len(p.visited) == inst.n
    assert p.info["latency_phase"] is True
    # the seed already covers every node: no coverage iteration is needed
    assert p.info["iterations"] < 40
    assert p.info["latency_iterations"] == 40 * p.info["workers"]  # 40 per search chain
