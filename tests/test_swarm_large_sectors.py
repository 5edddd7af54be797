"""``swarm`` above its decomposition threshold: regions drawn as angular sectors.

Where every UAV starts at the source, the regions are sectors seen from the source, one
per UAV (:func:`swarmsearch.planners._swarm_large._sectors`). The tests lower the
thresholds (as in ``test_swarm_large.py``) and check the sectors and the plans
independently of the planner: angles and round trips recomputed here, tours from the
start node to the source within their budgets, no node twice, never below GB.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

import swarmsearch
from swarmsearch.instance import Instance
from swarmsearch.planners import _swarm_large as large
from swarmsearch.planners import swarm
from swarmsearch.planners.registry import Output
from test_swarm_large import _check, _field


@pytest.fixture
def small_threshold(monkeypatch):
    """Decompose from 200 nodes on, into regions of about 120 (at most 192) nodes."""
    monkeypatch.setattr(large, "LARGE_NODES", 200)
    monkeypatch.setattr(large, "REGION_TARGET", 120)


def _angles(inst: Instance, nodes: np.ndarray) -> np.ndarray:
    d = inst.coords[nodes] - inst.coords[inst.source]
    return np.arctan2(d[:, 1], d[:, 0])


def _round_trip(inst: Instance, v: int, k: int) -> float:
    """Calm, straight legs: out and back at UAV ``k``'s airspeed, plus the waypoint time."""
    d = float(np.hypot(*(inst.coords[v] - inst.coords[inst.source])))
    return 2.0 * d / inst.speeds[k] + inst.waypoint_time


def _centre_field(n: int, uavs: int, fraction: float, seed: int) -> Instance:
    """Uniform nodes all round a source in the middle of the field."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-1000.0, 1000.0, size=(n - 1, 2))
    coords = np.vstack([[0.0, 0.0], pts])
    budget = fraction * 0.7124 * math.sqrt(n * 2000.0**2) / (uavs * 10.0)
    return Instance(coords, source=0, speed=10.0, budgets=[budget] * uavs, name="centre")


@pytest.mark.parametrize(
    "inst",
    [
        _field("uniform", 500, 6, 0.5, 0),
        _field("far", 400, 4, 0.6, 4),
        _centre_field(500, 7, 0.4, 1),
        _field("uniform", 400, 3, 0.3, 2).replace(
            budgets=[300.0, 500.0, 800.0], speeds=[10.0, 8.0, 12.0]
        ),
    ],
    ids=["corner", "far-cluster", "centre", "mixed-uavs"],
)
def test_sectors_are_disjoint_arcs_in_reach_shared_by_range(inst):
    weights = swarm._node_weights(inst, every_node=False)
    parts, trip = large._sectors(inst, weights)
    assert len(parts) == inst.n_uavs
    every = np.concatenate(parts)
    assert len(every) == len(set(every.tolist()))  # disjoint
    assert inst.source not in every.tolist()
    # each node in its UAV's reach (recomputed), and every node in reach of its sector's
    # UAV is in it; the rest of the nodes are nobody's
    for k, part in enumerate(parts):
        for v in part.tolist():
            assert _round_trip(inst, v, k) <= inst.budgets[k] * (1 + 1e-9)
            assert trip[v] == pytest.approx(_round_trip(inst, v, k))
    # arcs: sorted round the circle from the widest gap, the sectors come one after the
    # other (a sector's angles do not interleave with another's)
    nodes = np.flatnonzero(weights > 0)
    a = _angles(inst, nodes)
    order = np.argsort(a, kind="stable")
    gaps = np.diff(a[order], append=a[order][0] + 2 * np.pi)
    start = (int(np.argmax(gaps)) + 1) % len(nodes)
    ring = nodes[np.roll(order, -start)]
    label = np.full(inst.n, -1)
    for k, part in enumerate(parts):
        label[part] = k
    seen = [int(x) for x in label[ring] if x >= 0]
    assert seen == sorted(seen)


def test_sector_sizes_follow_budget_times_airspeed():
    # budgets that reach every node: no reach cut, so the sizes are the shares themselves
    inst = _field("uniform", 401, 3, 0.3, 2).replace(
        budgets=[3000.0, 6000.0, 4500.0], speeds=[10.0, 10.0, 20.0]
    )
    weights = swarm._node_weights(inst, every_node=False)
    parts, _ = large._sectors(inst, weights)
    assert [len(p) for p in parts] == [67, 133, 200]  # ranges 30, 60, 90 km: 400 nodes


@pytest.mark.parametrize("objective", ["coverage", "latency"])
@pytest.mark.parametrize(
    ("kind", "n", "uavs", "fraction", "seed"),
    # (with regions this small, 120 nodes, they are close: 137 against 135 and 633 against
    # 619 here, and on the 6-cluster field of seed 12, 800 nodes and 10 UAVs, 244 against
    # 250; at 5,000-100,000 nodes the sectors lead by 0-50 %, see REGIONS)
    [("uniform", 900, 12, 0.5, 11), ("far", 800, 10, 0.5, 15)],
)
def test_sectors_beat_gb_tour_regions_where_many_uavs_share_a_source(
    monkeypatch, small_threshold, objective, kind, n, uavs, fraction, seed
):
    inst = _field(kind, n, uavs, fraction, seed)
    gb = swarmsearch.plan(inst, "gb")
    found = {}
    for how in ("gb", "sectors"):
        monkeypatch.setattr(large, "REGIONS", how)
        p = swarmsearch.plan(inst, "swarm", rng=0, iterations=30, objective=objective)
        assert p.info["regions_from"] == how
        found[how] = _check(inst, p.tours)
    assert found["sectors"] > found["gb"] >= len(gb.visited) - 1


def test_centre_source_plans_are_feasible_and_above_gb(small_threshold):
    inst = _centre_field(600, 8, 0.4, 3)
    gb = swarmsearch.plan(inst, "gb")
    p = swarmsearch.plan(inst, "swarm", rng=0, iterations=20, objective="coverage")
    assert p.info["regions_from"] == "sectors"
    assert _check(inst, p.tours) > len(gb.visited) - 1


def _idle(sub, gen, limit, goal, count):
    """A region search that flies nothing (to check the floor)."""
    return Output([[sub.starts[k], sub.source] for k in range(sub.n_uavs)], {"iterations": 0})


def _plan_large(inst, solve, *, began=None, time_limit=None, iterations=5, **kw):
    """:func:`large.plan_large` with objective coverage and region searches ``solve``."""
    return large.plan_large(
        inst,
        np.random.default_rng(0),
        began=time.perf_counter() if began is None else began,
        time_limit=time_limit,
        objective="coverage",
        iterations=iterations,
        solve=solve,
        weights=swarm._node_weights(inst, every_node=False),
        **kw,
    )


def test_a_sector_plan_below_gb_gives_way_to_gb(small_threshold):
    inst = _field("uniform", 500, 6, 0.5, 0)
    seen: list[tuple[float, float]] = []
    out = _plan_large(inst, _idle, record=lambda score, arrival: seen.append((score, arrival)))
    gb = swarmsearch.plan(inst, "gb")
    assert out.info["regions_from"] == "sectors" and out.info["seed"] == "gb"
    assert [list(t) for t in out.tours] == [list(t) for t in gb.tours]
    assert [s for s, _ in seen] == [len(gb.visited) - 1]  # GB's, once: nothing beat it


def test_start_nodes_off_the_source_keep_gb_tour_regions(small_threshold):
    base = _field("uniform", 500, 4, 0.5, 5)
    inst = base.replace(starts=[0, 17, 42, 0])
    p = swarmsearch.plan(inst, "swarm", rng=0, iterations=10, objective="coverage")
    assert p.info["regions_from"] == "gb"
    assert p.is_feasible()


def test_mid_sizes_decompose_only_into_two_sectors_or_more(monkeypatch):
    monkeypatch.setattr(large, "SECTOR_NODES", 300)
    monkeypatch.setattr(large, "REGION_TARGET", 600)  # with a limit: 100-600 nodes a region
    inst = _field("uniform", 500, 6, 0.5, 0)
    rate = large.REGION_RATE
    assert large.decomposes(inst, "coverage", 200 * 500 / rate, None)  # target 200 nodes
    assert large.decomposes(inst, "latency", 200 * 500 / rate, None)
    assert not large.decomposes(inst, "coverage", 600 * 500 / rate, None)  # one region
    assert not large.decomposes(inst, "coverage", None, 10)  # target 600 with iterations
    assert not large.decomposes(inst, "total-time", 1e-3, None)  # cover-all: dense
    assert not large.decomposes(inst, "makespan", 1e-3, None)
    assert not large.decomposes(inst.replace(starts=[0, 0, 7, 0, 0, 0]), "coverage", 1e-3, None)
    small = _field("uniform", 299, 6, 0.5, 0)
    assert not large.decomposes(small, "coverage", 1e-3, None)
    alone = _field("uniform", 500, 1, 0.5, 0)
    assert not large.decomposes(alone, "coverage", 1e-3, None)
    monkeypatch.setattr(large, "REGION_TARGET", 120)
    assert large.decomposes(inst, "coverage", None, 10)


def test_a_mid_size_plan_by_sectors_is_feasible_and_above_gb(monkeypatch):
    monkeypatch.setattr(large, "SECTOR_NODES", 300)
    monkeypatch.setattr(large, "REGION_TARGET", 120)
    inst = _field("uniform", 900, 12, 0.5, 11)
    gb = swarmsearch.plan(inst, "gb")
    p = swarmsearch.plan(inst, "swarm", rng=0, iterations=20, objective="coverage")
    assert p.info["regions_from"] == "sectors" and p.info["decomposed"] >= 2
    assert _check(inst, p.tours) > len(gb.visited) - 1
    dense = swarmsearch.plan(
        inst, "swarm", rng=0, iterations=20, objective="total-time", fallback=True
    )
    assert "regions_from" not in dense.info


@pytest.mark.parametrize("limit", [0.02, 0.05, 0.2, 10.0])
def test_gb_gets_most_of_a_short_limit(monkeypatch, small_threshold, limit):
    # the time kept back for putting the plan together is at most a fifth of the limit
    # (a fixed 0.05 s cut GB short at once under a 0.05 s limit: a plan of no tour)
    calls: list[float] = []
    real = large.greedy_best

    def spy(*args, **kwargs):
        calls.append(kwargs["deadline"])
        return real(*args, **kwargs)

    monkeypatch.setattr(large, "greedy_best", spy)
    inst = _field("uniform", 500, 6, 0.5, 0)
    began = time.perf_counter()
    out = _plan_large(inst, _idle, began=began, time_limit=limit, iterations=None)
    assert calls[0] >= began + 0.8 * limit - 1e-9 and calls[0] <= began + limit
    assert out.info["seed"] == "gb" or out.info.get("gb_cut_short")


def test_a_sector_far_larger_than_its_tours_is_cut_to_the_nearest_nodes(small_threshold):
    # two UAVs of short range on 3,000 nodes: GB visits ~200, a sector holds ~1,100
    inst = _field("uniform", 3000, 2, 0.1, 21)
    weights = swarm._node_weights(inst, every_node=False)
    parts, trip = large._sectors(inst, weights)
    gb = swarmsearch.plan(inst, "gb")
    seen: list[np.ndarray] = []

    def spy(sub, gen, limit, goal, count):
        seen.append(np.asarray(sub.coords))
        return _idle(sub, gen, limit, goal, count)

    _plan_large(inst, spy, iterations=3, group=1)
    visits = len(gb.visited) - 1
    cap = int(large.REGION_CAP * large.REGION_TARGET)
    assert len(seen) == 2 and all(len(p) > 3 * max(cap, visits) for p in parts)
    for k, coords in enumerate(seen):
        keep = max(cap, int(large.SECTOR_TRIM * visits / 2))  # equal ranges: half each
        assert len(coords) - 1 == keep  # the source and the region's nodes
        # the nodes kept are those of the shortest round trips in the sector
        held = {tuple(c) for c in coords[1:].tolist()}
        inside = [v for v in parts[k].tolist() if tuple(inst.coords[v].tolist()) in held]
        dropped = [v for v in parts[k].tolist() if tuple(inst.coords[v].tolist()) not in held]
        assert len(inside) == keep
        assert max(trip[inside]) <= min(trip[dropped])
