"""``swarm`` above its decomposition threshold (issue 14, "Scale to 100,000 waypoints").

The threshold and the region sizes are module constants of
:mod:`swarmsearch.planners._swarm_large`; the tests lower them so that a few hundred
nodes take the large path (several regions), and check its plans independently of the
planner and of ``Plan``: tours from the start node to the source, each within its
budget by flight times recomputed here, valid node ids, no node visited twice.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import swarmsearch
from benchsupport import run_bench
from swarmsearch.errors import TooLargeError, UnsupportedError
from swarmsearch.instance import Instance
from swarmsearch.planners import _swarm_large as large


@pytest.fixture
def small_threshold(monkeypatch):
    """Decompose from 200 nodes on, into regions of about 120 (at most 192) nodes."""
    monkeypatch.setattr(large, "LARGE_NODES", 200)
    monkeypatch.setattr(large, "REGION_TARGET", 120)


def _field(kind: str, n: int, uavs: int, fraction: float, seed: int) -> Instance:
    rng = np.random.default_rng(seed)
    side = 2000.0
    if kind == "uniform":
        pts = rng.uniform(0, side, size=(n - 1, 2))
    elif kind == "clusters":
        centres = rng.uniform(0, side, size=(6, 2))
        pts = centres[rng.integers(0, 6, size=n - 1)] + rng.normal(0, 60, size=(n - 1, 2))
    else:  # "far": most nodes near the source, one cluster far out
        near = rng.uniform(0, 600, size=(n - 1 - n // 5, 2))
        far = np.array([1800.0, 1800.0]) + rng.normal(0, 50, size=(n // 5, 2))
        pts = np.vstack([near, far])
    coords = np.vstack([[0.0, 0.0], pts])
    tour = 0.7124 * math.sqrt(n * side * side)
    budget = fraction * tour / (uavs * 10.0)
    return Instance(coords, source=0, speed=10.0, budgets=[budget] * uavs, name=kind)


def _flight_time(inst: Instance, tour: list[int]) -> float:
    """Calm, same-speed instances only: the sum of the legs' lengths / speed."""
    xy = inst.coords[np.asarray(tour)]
    return float(np.hypot(*np.diff(xy, axis=0).T).sum() / inst.speed)


def _check(inst: Instance, tours: tuple[tuple[int, ...], ...]) -> int:
    """Assert the rules independently; return the number of distinct nodes visited."""
    assert len(tours) == inst.n_uavs
    inner: list[int] = []
    for k, tour in enumerate(tours):
        assert tour[0] == inst.starts[k] and tour[-1] == inst.source
        assert all(0 <= v < inst.n for v in tour)
        assert _flight_time(inst, list(tour)) <= inst.budgets[k] * (1 + 1e-9)
        inner += list(tour[1:-1])
    assert len(inner) == len(set(inner)), "a node is visited twice"
    assert inst.source not in inner
    return len(set(inner))


CASES = [
    ("uniform", 500, 6, 0.5, 0),
    ("uniform", 400, 3, 0.8, 1),
    ("clusters", 500, 6, 0.4, 2),
    ("uniform", 450, 8, 0.15, 3),  # tight budgets
    ("far", 400, 4, 0.6, 4),  # one far cluster
]


@pytest.mark.parametrize(("kind", "n", "uavs", "fraction", "seed"), CASES)
@pytest.mark.parametrize("objective", ["coverage", "latency"])
def test_large_path_is_feasible_and_never_below_gb(
    small_threshold, kind, n, uavs, fraction, seed, objective
):
    inst = _field(kind, n, uavs, fraction, seed)
    gb = swarmsearch.plan(inst, "gb")
    p = swarmsearch.plan(inst, "swarm", rng=seed, iterations=20, objective=objective)
    assert p.info["decomposed"] >= 1  # the large path ran
    covered = _check(inst, p.tours)
    assert covered >= _check(inst, gb.tours)
    assert p.is_feasible()
    if objective == "latency":  # says how many regions got to their latency phase
        assert 0 <= p.info["latency_phase"] <= p.info["decomposed"]
    # the regions are disjoint and hold every visited node
    assert sum(r["nodes"] for r in p.info["regions"]) <= n - 1


def test_large_path_beats_gb_where_gb_wastes_its_return_flights(small_threshold):
    inst = _field("uniform", 500, 6, 0.5, 0)
    gb = swarmsearch.plan(inst, "gb")
    p = swarmsearch.plan(inst, "swarm", rng=0, iterations=50, objective="coverage")
    assert len(p.visited) > len(gb.visited)
    assert p.info["kept_gb"] < p.info["decomposed"]


def test_start_nodes_and_mixed_speeds(small_threshold):
    base = _field("uniform", 500, 4, 0.5, 5)
    inst = base.replace(starts=[0, 17, 42, 0], speeds=[10.0, 12.0, 8.0, 10.0])
    gb = swarmsearch.plan(inst, "gb")
    p = swarmsearch.plan(inst, "swarm", rng=0, iterations=20, objective="coverage")
    assert p.info["decomposed"] >= 2
    assert p.is_feasible()
    for k, tour in enumerate(p.tours):
        assert tour[0] == inst.starts[k] and tour[-1] == inst.source
    inner = [v for t in p.tours for v in t[1:-1]]
    assert len(inner) == len(set(inner))
    assert p.score >= gb.score


def test_slices_of_the_time_limit_add_up_to_at_most_the_limit(small_threshold):
    inst = _field("uniform", 600, 8, 0.5, 6)
    limit = 2.0
    p = swarmsearch.plan(inst, "swarm", rng=0, time_limit=limit, objective="coverage")
    regions = p.info["regions"]
    assert p.info["decomposed"] == len(regions) >= 2
    searched = [r for r in regions if r.get("limit", 0.0) > 0]
    assert searched
    # each region's slice is a share of the time left when it began: it ends in the limit
    for r in searched:
        assert r["at"] + r["limit"] <= limit
    assert p.is_feasible()


def test_progress_reports_the_plans_score_as_regions_finish(small_threshold):
    inst = _field("uniform", 500, 6, 0.5, 0)
    seen: list[tuple[float, float, float]] = []
    p = swarmsearch.plan(
        inst,
        "swarm",
        rng=0,
        iterations=20,
        objective="coverage",
        progress=lambda *a: seen.append(a),
    )
    scores = [s for _, s, _ in seen]
    assert scores == sorted(scores) and len(scores) >= 2
    # the planner's score: the source counts for nothing
    assert scores[-1] == pytest.approx(p.score - inst.scores[inst.source])


@pytest.mark.parametrize("objective", ["total-time", "makespan"])
def test_cover_all_objectives_are_refused_above_the_threshold(small_threshold, objective):
    inst = _field("uniform", 300, 3, 0.5, 0)
    with pytest.raises(UnsupportedError, match="latency or coverage"):
        swarmsearch.plan(inst, "swarm", objective=objective)


def test_registry_bound_is_one_hundred_thousand_nodes():
    coords = np.random.default_rng(0).uniform(0, 10_000, size=(large.MAX_NODES + 1, 2))
    inst = Instance(coords, source=0, speed=10.0, budgets=[600.0])
    with pytest.raises(TooLargeError, match=r"limited to 100000 nodes.*gb"):
        swarmsearch.plan(inst, "swarm")


def test_no_n_by_n_matrix_in_the_large_path_or_the_plan_checks(monkeypatch, small_threshold):
    """With the dense limit between the regions' sizes and the instance's (any n x n cost
    matrix raises), the large path, ``Plan.violations()`` and the figures still work."""
    from swarmsearch import instance as instance_module

    monkeypatch.setattr(instance_module, "DENSE_LIMIT", 250)
    inst = _field("uniform", 400, 4, 0.5, 0)
    with pytest.raises(TooLargeError):
        inst.replace().cost_matrix()  # the patch bites
    p = swarmsearch.plan(inst, "swarm", rng=0, iterations=10, objective="coverage")
    assert p.violations() == [] and p.figures()["feasible"]
    _check(inst, p.tours)


@pytest.mark.slow
def test_bench_large_quick_runs_end_to_end(tmp_path):
    out = run_bench("bench_large.py", "--quick", "--out", str(tmp_path), timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    text = (tmp_path / "large.md").read_text()
    assert "every plan feasible: **yes**" in text
    assert (tmp_path / "large.csv").read_text().count("\n") == 3  # header + two rows


@pytest.mark.parametrize("objective", ["coverage", "latency"])
def test_regions_with_nothing_to_add_are_not_searched_for_coverage(small_threshold, objective):
    # budgets for ~3 x the field's tour: GB visits every node, no region has a node to add
    inst = _field("uniform", 400, 4, 3.0, 7)
    gb = swarmsearch.plan(inst, "gb")
    assert len(gb.visited) == inst.n
    p = swarmsearch.plan(inst, "swarm", rng=0, iterations=5, objective=objective)
    regions = p.info["regions"]
    assert p.info["decomposed"] == len(regions) >= 2
    assert _check(inst, p.tours) == inst.n - 1
    searched = [r for r in regions if "iterations" in r]
    if objective == "coverage":  # nothing to gain: no set-up, no search
        assert searched == [] and p.info["kept_gb"] == len(regions)
        assert [list(t) for t in p.tours] == [list(t) for t in gb.tours]
    else:  # the arrival times can still be shortened
        assert len(searched) == len(regions)
