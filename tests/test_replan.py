from __future__ import annotations

import itertools

import numpy as np
import pytest

import swarmsearch
from swarmsearch import InvalidInstanceError, generators
from swarmsearch.replan import residual_instance


@pytest.mark.parametrize("method", ["gb", "dp", "cv-opt", "cv-ax"])
def test_replan_mid_flight_keeps_visited_and_gets_everyone_home(method):
    inst = generators.grid(12, 12, 1200, 1200, n_uavs=3, budget_min=8, budget_max=10, rng=1)
    first = swarmsearch.plan(inst, method)
    # fly every tour halfway (by node count), UAV 1 is lost
    visited, positions, remaining = set(), [], []
    for k, tour in enumerate(first.tours):
        flown = tour[: max(2, len(tour) // 2)]
        visited.update(flown)
        positions.append(None if k == 1 else tuple(inst.coords[flown[-1]] + [3.0, -2.0]))
        remaining.append(inst.budgets[k] - inst.path_time(flown) - 0.5)
    res = residual_instance(inst, visited, positions, remaining)
    assert res.uavs == (0, 2) and res.stranded == ()
    assert set(res.nodes[1 : 1 + inst.n - len(visited | {0})]).isdisjoint(visited)
    plan = swarmsearch.plan(res.instance, method)
    assert plan.is_feasible()
    routes = res.to_original(plan)
    for k, route in routes.items():
        assert route[-1] == inst.source
        assert not set(route[:-1]) & visited  # a visited node stays visited
        xy = np.array(positions[k])
        steps = [xy, *inst.coords[route]]
        time = sum(np.hypot(*(b - a)) for a, b in itertools.pairwise(steps)) / inst.speed
        assert time <= remaining[k] * (1 + 1e-9)
    # the lost UAV's unvisited nodes are open to the others
    lost_unvisited = set(first.tours[1]) - visited
    assert lost_unvisited <= set(res.nodes)


def test_stranded_uav_is_reported_not_planned():
    inst = generators.grid(5, 5, 500, 500, n_uavs=2, rng=0)
    res = residual_instance(inst, [0, 1], [(400.0, 400.0), (100.0, 0.0)], [10.0, 100.0])
    assert res.stranded == (0,) and res.uavs == (1,)
    with pytest.raises(InvalidInstanceError, match="no UAV left"):
        residual_instance(inst, [], [None, None], [10.0, 10.0])
    with pytest.raises(InvalidInstanceError, match="visited node"):
        residual_instance(inst, [99], [None, (0.0, 0.0)], [10.0, 10.0])
