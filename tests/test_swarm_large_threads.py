"""``swarm`` above its decomposition threshold: region searches in threads.

The tests lower the thresholds (as in ``test_swarm_large.py``) so that a few hundred nodes
take the large path, and check the plans independently of the planner: tours from the
start node to the source within their budgets (flight times recomputed here), valid ids,
no node twice, never below GB.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

import swarmsearch
from swarmsearch.planners import _swarm_large as large
from swarmsearch.planners import swarm
from test_swarm_large import _check, _field


@pytest.fixture
def small_threshold(monkeypatch):
    """Decompose from 200 nodes on, into regions of about 120 (at most 192) nodes."""
    monkeypatch.setattr(large, "LARGE_NODES", 200)
    monkeypatch.setattr(large, "REGION_TARGET", 120)


@pytest.mark.parametrize("objective", ["coverage", "latency"])
def test_iterations_runs_give_the_same_plan_with_one_or_two_threads(
    monkeypatch, small_threshold, objective
):
    inst = _field("clusters", 700, 8, 0.4, 2)
    monkeypatch.setattr(large, "REGION_TARGET", 50)  # ~225 nodes in reach: 4 or more regions
    plans = []
    for workers in (1, 2, 2):
        p = swarmsearch.plan(
            inst, "swarm", rng=3, iterations=15, objective=objective, workers=workers
        )
        assert p.info["workers"] == workers and p.info["decomposed"] >= 3
        plans.append([list(t) for t in p.tours])
    assert plans[0] == plans[1] == plans[2]
    _check(inst, tuple(tuple(t) for t in plans[0]))


def _plan_large(inst, solve, workers, **kw):
    weights = swarm._node_weights(inst, every_node=False)
    return large.plan_large(
        inst,
        np.random.default_rng(0),
        began=time.perf_counter(),
        time_limit=kw.get("time_limit"),
        objective="coverage",
        iterations=kw.get("iterations", 5),
        solve=solve,
        weights=weights,
        workers=workers,
    )


def _dense(sub, gen, limit, goal, count):
    run = swarm._Run(time.perf_counter(), limit, None, counted=count is not None)
    return swarm._solve(sub, gen, run, goal, count, False)


def test_two_region_searches_run_at_once(small_threshold):
    # the first two searches wait for each other: with one search at a time the barrier
    # breaks (BrokenBarrierError after its timeout) instead of letting both through
    inst = _field("uniform", 600, 8, 0.5, 6)
    barrier = threading.Barrier(2, timeout=60)
    calls = []
    lock = threading.Lock()

    def solve(sub, gen, limit, goal, count):
        with lock:
            calls.append(threading.current_thread().name)
            first_two = len(calls) <= 2
        if first_two:
            barrier.wait()
        return _dense(sub, gen, limit, goal, count)

    out = _plan_large(inst, solve, workers=2)
    assert len(calls) >= 2 and len(set(calls[:2])) == 2
    assert all(name.startswith("swarm-region") for name in calls)
    gb = swarmsearch.plan(inst, "gb")
    assert _check(inst, tuple(tuple(t) for t in out.tours)) >= _check(inst, gb.tours)


class _Boom(RuntimeError):
    pass


@pytest.mark.parametrize("workers", [1, 2])
def test_an_error_in_a_region_search_surfaces_in_the_caller(small_threshold, workers):
    inst = _field("uniform", 600, 8, 0.5, 6)
    calls = []

    def solve(sub, gen, limit, goal, count):
        calls.append(1)
        if len(calls) == 2:
            raise _Boom("region search failed")
        return _dense(sub, gen, limit, goal, count)

    with pytest.raises(_Boom, match="region search failed"):
        _plan_large(inst, solve, workers=workers)


def test_threaded_slices_end_within_the_limit(small_threshold):
    inst = _field("uniform", 600, 8, 0.5, 6)
    limit = 2.0
    p = swarmsearch.plan(inst, "swarm", rng=0, time_limit=limit, objective="coverage", workers=2)
    regions = p.info["regions"]
    searched = [r for r in regions if r.get("limit", 0.0) > 0]
    assert p.info["workers"] == 2 and searched
    # each slice is a share of the thread-seconds left when it began: it ends in the limit
    for r in searched:
        assert r["at"] + r["limit"] <= limit
    gb = swarmsearch.plan(inst, "gb")
    assert _check(inst, p.tours) >= _check(inst, gb.tours)


def test_workers_below_one_is_refused(small_threshold):
    inst = _field("uniform", 300, 3, 0.5, 0)
    with pytest.raises(swarmsearch.errors.UnsupportedError, match="workers"):
        _plan_large(inst, _dense, workers=0)
