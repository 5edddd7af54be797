"""The numba grid of buckets (GridNearest) gives the dense matrix's answers, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reference import reference_dp, reference_gb
from strategies import instances
from swarmsearch import Instance, generators
from swarmsearch.planners import _nearest
from swarmsearch.planners.greedy import dual_path, greedy_best


def _clustered(n: int, rng: np.random.Generator) -> np.ndarray:
    centres = rng.uniform(0.0, 3000.0, size=(6, 2))
    pts = centres[rng.integers(0, 6, size=n)] + rng.normal(0.0, 60.0, size=(n, 2))
    return np.vstack([[0.0, 0.0], pts])


def _field(kind: str, seed: int) -> Instance:
    """Fields of 600-1,200 nodes with what can go wrong in a nearest-node search."""
    rng = np.random.default_rng(seed)
    if kind == "lattice":  # every node has several neighbours at exactly the same time
        inst = generators.grid(25, 30, 1200, 1450, n_uavs=4, rng=seed)
    elif kind == "clustered":
        inst = Instance(_clustered(900, rng), 0, 10.0, [900.0] * 5)
    else:
        inst = Instance(
            np.vstack([[0.0, 0.0], rng.uniform(0, 2500, (1000, 2))]), 0, 10.0, [800.0] * 5
        )
    return inst


#: The flight models the grid serves: calm, wind, mixed speeds with a waypoint time,
#: start nodes away from the source.
MODELS = {
    "calm": {},
    "wind": {"wind": (5.0, -3.5)},
    "mixed": {"speeds": "mixed", "waypoint_time": 2.0, "wind": (-2.0, 1.0)},
    "starts": {"starts": "random", "wind": (0.0, 4.0)},
}


def _model(inst: Instance, name: str, seed: int) -> Instance:
    change = dict(MODELS[name])
    rng = np.random.default_rng(seed + 100)
    if change.get("speeds") == "mixed":
        change["speeds"] = [10.0, 14.0, 8.5, 10.0, 12.0][: inst.n_uavs]
    if change.get("starts") == "random":
        change["starts"] = rng.choice(np.arange(1, inst.n), size=inst.n_uavs, replace=False)
        change["starts"] = [int(v) for v in change["starts"]]
    return inst.replace(**change)


@pytest.mark.parametrize("kind", ["uniform", "clustered", "lattice"])
@pytest.mark.parametrize("model", sorted(MODELS))
def test_grid_queries_equal_the_dense_matrix_through_rebuilds(kind, model):
    inst = _model(_field(kind, 3), model, 3)
    visited = np.zeros(inst.n, dtype=bool)
    visited[inst.source] = True
    grid = _nearest.GridNearest(inst, visited)
    dense = _nearest.DenseNearest(inst, visited)
    rng = np.random.default_rng(7)
    for step in range(inst.n - 1):  # down to nothing left: the grid is rebuilt ~10 times
        i, k = int(rng.integers(inst.n)), int(rng.integers(inst.n_uavs))
        j = dense.nearest(i, k)
        assert grid.nearest(i, k) == j
        assert grid.nearest_to(i, k) == dense.nearest_to(i, k)
        assert grid.arc(i, j, k) == dense.arc(i, j, k)  # bit for bit
        assert grid.remaining == dense.remaining
        if step % 3 == 0:
            j = dense.nearest_to(i, k)
        dense.visit(j)
        grid.visit(j)
    assert grid.nearest(1, 0) is None and grid.remaining == 0


@pytest.mark.parametrize("kind", ["uniform", "clustered", "lattice"])
@pytest.mark.parametrize("model", sorted(MODELS))
@pytest.mark.parametrize("method", [greedy_best, dual_path])
def test_grid_gb_and_dp_give_the_dense_tours(monkeypatch, kind, model, method):
    inst = _model(_field(kind, 11), model, 11)
    dense = method(inst, dense=True).tours
    grid = method(inst, dense=False).tours
    assert grid == dense
    assert sum(map(len, dense)) > 4 * inst.n_uavs  # the UAVs went somewhere
    monkeypatch.setattr(_nearest, "USE_GRID", False)  # the k-d tree, the general fallback
    assert method(inst, dense=False).tours == dense


@settings(max_examples=200, deadline=None)
@given(instances(max_nodes=14))
def test_grid_gb_and_dp_are_the_papers_algorithms(inst):
    # integer coordinates: ties and repeated points; budgets drawn down to the exact time
    assert [list(t) for t in greedy_best(inst, dense=False).tours] == reference_gb(inst)
    assert [list(t) for t in dual_path(inst, dense=False).tours] == reference_dp(inst)


@pytest.mark.parametrize(
    ("budget", "tour"),
    [
        (4.0, [0, 1, 2, 0]),  # 1 + 1 + 2 s: exactly the budget still flies (> retires, not >=)
        (3.999, [0, 1, 0]),  # the way home counts: node 2 would fit without it
        (2.0, [0, 1, 0]),
        (1.999, [0, 0]),
    ],
)
def test_grid_gb_budget_test_is_the_papers(budget, tour):
    inst = Instance([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]], 0, 10.0, [budget])
    assert list(greedy_best(inst, dense=False).tours[0]) == tour
    assert list(greedy_best(inst, dense=True).tours[0]) == tour


def test_grid_gb_ties_go_to_the_lowest_index():
    # nodes 1-4 all 10 s from the source; each then nearest to a different one
    coords = [[0.0, 0.0], [0.0, 100.0], [100.0, 0.0], [-100.0, 0.0], [0.0, -100.0]]
    inst = Instance(coords, 0, 10.0, [25.0, 25.0, 25.0])
    assert [list(t) for t in greedy_best(inst, dense=False).tours] == [
        [0, 1, 0],
        [0, 2, 0],
        [0, 3, 0],
    ]


def test_grid_serves_straight_legs_only():
    from shapely.geometry import MultiPolygon, box

    from swarmsearch.airspace import Airspace

    inst = generators.random(50, 1000, 1000, rng=1)
    zone = Airspace.build(MultiPolygon([box(400.0, 400.0, 420.0, 420.0)]), margin=1.0)
    routed = inst.replace(airspace=zone)
    assert isinstance(
        _nearest.nearest_oracle(inst, np.zeros(inst.n, bool), False), _nearest.GridNearest
    )
    assert isinstance(
        _nearest.nearest_oracle(routed, np.zeros(inst.n, bool), False), _nearest.SpatialNearest
    )
    with pytest.raises(ValueError, match="straight legs"):
        _nearest.GridNearest(routed, np.zeros(inst.n, bool))


def test_grid_gb_stops_at_its_deadline_within_budgets():
    inst = _field("uniform", 2)
    out = greedy_best(inst, dense=False, deadline=0.0)  # long past
    assert out.info == {"cut_short": True}
    assert [list(t) for t in out.tours] == [[0, 0]] * inst.n_uavs


@settings(max_examples=150, deadline=None)
@given(instances(max_nodes=30), st.integers(0, 2**32 - 1))
def test_grid_gb_and_dp_equal_the_matrix_in_any_flight_model(inst, seed):
    rng = np.random.default_rng(seed)
    speeds = [float(inst.speed * rng.choice([0.5, 1.0, 1.5])) for _ in range(inst.n_uavs)]
    angle = rng.uniform(0, 2 * np.pi)
    gust = 0.9 * min(speeds) * float(rng.choice([0.0, 0.3, 0.9]))
    model = inst.replace(
        speeds=speeds,
        wind=(gust * np.cos(angle), gust * np.sin(angle)),
        waypoint_time=float(rng.choice([0.0, 0.5, 3.0])),
    )
    for method in (greedy_best, dual_path):
        assert method(model, dense=False).tours == method(model, dense=True).tours
