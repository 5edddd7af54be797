"""The latency objective where the budgets are too tight to visit everything (issue 14).

The latency of a plan is recomputed here from the wind triangle of ``reference.py``
(score-weighted mean time to first sight over the visited nodes), not from the planner.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from reference import independent_violations, leg_time, tour_time
from swarmsearch import Instance
from swarmsearch.planners import plan
from swarmsearch.planners import swarm as sw


def sighted(inst: Instance, tours) -> float:
    """Score-weighted mean first-sight time (from take-off) over the visited scoring nodes."""
    total = weight = 0.0
    seen: set[int] = set()
    for k, tour in enumerate(tours):
        clock = 0.0
        for a, b in itertools.pairwise(tour):
            clock += leg_time(inst, k, a, b)
            if b != inst.source and b != a:
                if b not in seen and inst.scores[b] > 0:
                    total += inst.scores[b] * clock
                    weight += inst.scores[b]
                    seen.add(b)
                clock += inst.waypoint_time
    return total / weight if weight else math.nan


def loop(wind: tuple[float, float] = (0.0, 0.0), budget: float = 1000.0) -> Instance:
    """A square loop from the source; the scores all lie on its last side."""
    side = [(100.0 * i, 0.0) for i in range(1, 5)]
    up = [(400.0, 100.0 * i) for i in range(1, 5)]
    back = [(400.0 - 100.0 * i, 400.0) for i in range(1, 5)]
    down = [(0.0, 400.0 - 100.0 * i) for i in range(1, 4)]
    coords = np.array([(0.0, 0.0), *side, *up, *back, *down])
    scores = np.ones(len(coords))
    scores[0] = 0.0
    scores[-7:] = 20.0  # the far side and the way down
    return Instance(coords, source=0, speed=10.0, budgets=[budget], scores=scores, wind=wind)


def _context(inst: Instance) -> sw._Context:
    weights = sw._node_weights(inst, every_node=False)
    ctx = sw._setup(inst, weights, np.array(inst.budgets, dtype=np.float64), None)
    assert ctx is not None
    return ctx


def test_a_tour_is_flown_the_way_round_that_sees_its_score_sooner() -> None:
    inst = loop()
    forward = [list(range(inst.n)) + [0]]
    ctx = _context(inst)
    out, turned = sw._orient(ctx, forward)
    assert turned == 1 and out == [forward[0][::-1]]
    assert sighted(inst, out) < 0.7 * sighted(inst, forward)
    assert tour_time(inst, out[0]) == pytest.approx(tour_time(inst, forward[0]))
    # the way that already sees the score first is kept
    again, turned = sw._orient(ctx, out)
    assert turned == 0 and again == out


def test_in_wind_a_closed_tour_reversed_takes_as_long_and_is_still_turned() -> None:
    """In a uniform wind a closed tour takes the same time either way round: each leg's
    time is (sqrt(v^2 - (w x u)^2) - w.u) L / (v^2 - |w|^2), and the w.u L terms sum to
    w . (the tour's displacement) = 0. So turning a tour never breaks its budget."""
    windy = loop(wind=(4.0, 1.5))
    forward = list(range(windy.n)) + [0]
    ahead, back = tour_time(windy, forward), tour_time(windy, forward[::-1])
    assert back == pytest.approx(ahead, rel=1e-12)
    # each leg differs by far, though
    assert leg_time(windy, 0, 0, 1) < 0.8 * leg_time(windy, 0, 1, 0)
    # a budget the tour just fits
    tight = loop(wind=(4.0, 1.5), budget=ahead * (1 + 1e-12))
    out, turned = sw._orient(_context(tight), [forward])
    assert turned == 1 and not independent_violations(tight, out)
    assert sighted(tight, out) < sighted(tight, [forward])


def tight_field(seed: int) -> Instance:
    gen = np.random.default_rng(seed)
    coords = gen.uniform(0, 2000, size=(120, 2))
    coords[0] = (0.0, 0.0)
    scores = gen.integers(1, 6, size=120).astype(float)
    scores[0] = 0.0
    # far from the source scores count more: the coverage tours see them late
    scores *= 1 + (np.hypot(*coords.T) > 1500)
    return Instance(coords, source=0, speed=10.0, budgets=[420.0, 380.0], scores=scores)


def test_tight_budgets_keep_the_score_and_lower_the_latency() -> None:
    """With a fixed iteration count the latency objective's coverage phase is the coverage
    objective's search; its latency search at that score may only improve on it."""
    better = 0
    for seed in range(4):
        inst = tight_field(seed)
        cover = plan(inst, "swarm", rng=seed, iterations=40, objective="coverage")
        fast = plan(inst, "swarm", rng=seed, iterations=40, objective="latency")
        assert not independent_violations(inst, fast.tours)
        assert fast.info["latency_phase"] is False
        assert fast.info["latency_iterations"] == 40 * fast.info["workers"]  # per chain
        assert cover.coverage < 1.0  # the budgets are tight
        assert fast.score >= cover.score - 1e-9
        if fast.score > cover.score + 1e-9:
            better += 1
        else:
            assert sighted(inst, fast.tours) <= sighted(inst, cover.tours) + 1e-6
            better += sighted(inst, fast.tours) < 0.99 * sighted(inst, cover.tours)
    assert better >= 2  # the latency search does something


def test_the_tight_latency_benchmark_runs_and_checks_every_plan(tmp_path) -> None:
    from benchsupport import run_bench

    done = run_bench("bench_latency_tight.py", "--quick", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr[-2000:]
    rows = (tmp_path / "latency-tight.csv").read_text().splitlines()
    assert len(rows) == 2 and "latency_latency_min" in rows[0]
    report = (tmp_path / "latency-tight.md").read_text()
    assert "| random-300-2-tight | 0.5 | 0 |" in report
    refused = run_bench("bench_latency_tight.py", "--quick", "--write")
    assert refused.returncode == 2 and "--quick" in refused.stderr
