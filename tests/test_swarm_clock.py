"""The swarm planner's honest clock (issues 14/19): its kernels and set-up stop at the deadline.

No wall-clock assertion here: a deadline already in the past, and a clock array whose next
reading is a known number of work units away, make every stop deterministic; the tests
count work (moves, iterations, work units), never seconds.
"""

from __future__ import annotations

import numpy as np
import pytest

from swarmsearch import Instance, generators
from swarmsearch.errors import InfeasibleError
from swarmsearch.planners import _swarm_kernels as kern
from swarmsearch.planners import plan
from swarmsearch.planners import swarm as sw


def _free_tour_context(n: int, seed: int) -> tuple[sw._Context, sw.State]:
    """One UAV, no budget to speak of, a random tour through every node (lots to improve)."""
    inst = generators.random(n, 3000, 3000, n_uavs=1, rng=seed, budget_min=1e4, budget_max=1e4)
    ctx = sw._context(inst, sw._node_weights(inst, every_node=False), np.array([1e9]))
    order = np.random.default_rng(seed).permutation(np.arange(1, n))
    return ctx, sw._state(ctx, [[0, *order.tolist(), 0]])


def _consistent(ctx: sw._Context, st: sw.State) -> None:
    """Every node once, and the stored times equal to the tours' arc sums (recomputed)."""
    tours = sw._tours(st)
    inner = sorted(v for t in tours for v in t[1:-1])
    assert len(inner) == len(set(inner))
    for k, tour in enumerate(tours):
        assert st[2][k] == pytest.approx(ctx.arc_time(k, tour), rel=1e-9)
        assert st[2][k] <= ctx.budgets[k]


def _past(units: float = 0.0) -> np.ndarray:
    """A clock whose deadline has passed; it is read (and stops) after ``units`` of work."""
    clock = kern.new_clock(-1.0)
    clock[kern.LEFT] = units
    return clock


def test_local_search_with_a_past_deadline_makes_no_move() -> None:
    ctx, st = _free_tour_context(400, 0)
    before = sw._tours(st)
    ctx.pb[10][:] = _past()
    kern.mark_all(ctx.pb)
    assert kern.local_search(st, ctx.pb, ctx.buf, ctx.params[3], sw.MAX_ROUNDS) >= 1  # not done
    assert sw._tours(st) == before
    assert ctx.pb[10][kern.STOPPED] == 1.0


def test_local_search_stops_one_check_after_the_deadline_is_read() -> None:
    ctx, st = _free_tour_context(400, 1)
    length = st[2][0]
    ctx.pb[10][:] = _past(units=300.0)
    kern.mark_all(ctx.pb)
    kern.local_search(st, ctx.pb, ctx.buf, ctx.params[3], sw.MAX_ROUNDS)
    cut = ctx.pb[10][kern.UNITS]
    _consistent(ctx, st)
    assert st[2][0] < length  # it did improve before the reading
    # at most one step of work past the 300 units: one node examined (2 units) and the
    # tour rewritten by its move (400 / 16 units)
    assert cut <= 300.0 + 2.0 + 400 / 16 + 1e-9
    # the same search without a deadline runs to its end: far more work, a shorter tour
    ctx2, st2 = _free_tour_context(400, 1)
    kern.arm(ctx2.pb[10], None)
    kern.mark_all(ctx2.pb)
    kern.local_search(st2, ctx2.pb, ctx2.buf, ctx2.params[3], sw.MAX_ROUNDS)
    assert ctx2.pb[10][kern.UNITS] > 10 * cut
    assert st2[2][0] < st[2][0]


def test_ils_batch_with_a_past_deadline_runs_no_iteration() -> None:
    inst = generators.random(200, 2000, 3000, n_uavs=3, rng=2, budget_min=4, budget_max=6)
    ctx = sw._context(inst, sw._node_weights(inst, every_node=False), np.array(inst.budgets))
    best = sw._polish(ctx, sw._empty_tours(inst), None)
    rank = sw._rank(ctx, best)
    budgets = ctx.pb[1].copy()
    for units, most in ((0.0, 0), (3000.0, 63)):
        cur, cand = sw._copy(best), sw._copy(best)
        ctx.stats[:] = 0
        ctx.pb[10][:] = _past(units)
        gains = kern.ils_batch(
            cur, best, cand, ctx.pb, ctx.buf, 64, 0, 1.0, ctx.weight, -np.inf, ctx.params,
            ctx.stats,
        )  # fmt: skip
        assert ctx.stats[1] <= most  # iterations counted: only the whole ones
        assert np.array_equal(ctx.pb[1], budgets)  # an overfill cut short gives them back
        _consistent(ctx, cur)
        _consistent(ctx, best)
        if units == 0.0:
            assert gains == 0 and sw._rank(ctx, best) == rank


def test_tour_then_drop_gives_up_at_a_past_deadline() -> None:
    inst = generators.random(400, 3000, 3000, n_uavs=1, rng=3, budget_min=30, budget_max=30)
    ctx = sw._context(inst, sw._node_weights(inst, every_node=False), np.array(inst.budgets))
    tour = sw._tour_then_drop(ctx, None)
    assert tour is not None and ctx.arc_time(0, tour) <= inst.budgets[0]
    import time

    assert sw._tour_then_drop(ctx, time.perf_counter() - 1.0) is None


@pytest.mark.parametrize("units", [0.0, 200.0, 2000.0])
def test_greedy_edge_tour_and_drop_stop_at_the_deadline(units: float) -> None:
    inst = generators.random(300, 3000, 3000, n_uavs=1, rng=4)
    cost = inst.cost_matrix(0)
    nb = sw._neighbours(cost, 10)
    take = np.ones(inst.n, dtype=bool)
    full = kern.greedy_edge_tour(cost, nb, 0, 0, take, kern.new_clock())
    assert len(full) == inst.n + 1
    clock = _past(units)
    got = kern.greedy_edge_tour(cost, nb, 0, 0, take, clock)
    assert len(got) == 0 or got.tolist() == full.tolist()
    assert clock[kern.UNITS] <= units + inst.n / 16 + 1e-9 or len(got)
    score = np.ones(inst.n)
    label = np.zeros(inst.n, dtype=np.int64)
    budget = 0.3 * float(cost[full[:-1], full[1:]].sum())
    clock = _past(units)
    cut = kern.drop_to_budget(full, cost, score, label, budget, clock)
    assert len(cut) == 0  # hundreds of drops: none of these budgets of work suffices
    assert clock[kern.UNITS] <= units + (inst.n + 1) / 4 + 1e-9


def test_neighbour_lists_in_blocks_are_the_lists_and_stop_at_the_deadline(monkeypatch) -> None:
    inst = generators.random(300, 3000, 3000, n_uavs=1, rng=5)
    cost = inst.cost_matrix(0)
    masked = cost.copy()
    np.fill_diagonal(masked, np.inf)
    want = np.argsort(masked, axis=1, kind="stable")[:, :12]  # ties by index
    monkeypatch.setattr(sw, "ROW_BLOCK", 7 * inst.n)  # 43 blocks of 7 rows
    assert np.array_equal(sw._neighbours(cost, 12), want)
    import time

    with pytest.raises(sw._OutOfTime):
        sw._neighbours(cost, 12, time.perf_counter() - 1.0)


def test_a_set_up_too_long_for_the_limit_returns_gbs_plan(monkeypatch) -> None:
    inst = generators.random(300, 2000, 3000, n_uavs=3, rng=6, budget_min=4, budget_max=6)
    monkeypatch.setattr(sw, "_matrix_seconds", lambda instance: 1e9)
    p = plan(inst, "swarm", rng=0, time_limit=0.5)
    assert p.is_feasible(), p.violations()
    assert not inst.has_cost_matrix(0)  # it did not build the matrix
    assert p.tours == plan(inst, "gb").tours
    assert p.info["seed"] == "gb" and p.info["iterations"] == 0 and "set_up" in p.info
    # the cover-all objectives say that nothing covering every node was found
    with pytest.raises(InfeasibleError, match="too short"):
        plan(inst, "swarm", time_limit=0.5, objective="makespan")
    q = plan(inst, "swarm", time_limit=0.5, objective="makespan", fallback=True)
    assert q.info["fallback"] and q.is_feasible()
    # with an iteration count the clock does not rule: the search runs
    r = plan(inst, "swarm", rng=0, iterations=5)
    assert r.info["seed"] != "gb" or r.info["iterations"] == 5 * r.info["workers"]


def test_gb_past_its_deadline_flies_every_uav_home_feasibly() -> None:
    import time

    from swarmsearch.planners.greedy import greedy_best

    inst = generators.random(300, 2000, 3000, n_uavs=3, rng=7, budget_min=4, budget_max=6)
    inst = inst.replace(starts=[0, 5, 9])
    full = greedy_best(inst)
    assert full.info is None and all(len(t) > 2 for t in full.tours)
    cut = greedy_best(inst, deadline=time.perf_counter() - 1.0)
    assert cut.info == {"cut_short": True}
    assert cut.tours == [[0, 0], [5, 0], [9, 0]]  # no step taken: each UAV flies home


# -- the cost matrices (issue 14: the last part of the set-up that could not stop) ----------
def _zoned(n: int, seed: int) -> Instance:
    """Random nodes around a no-fly square, in wind."""
    from shapely.geometry import Polygon, box

    from swarmsearch.airspace import Airspace

    gen = np.random.default_rng(seed)
    pts = gen.uniform(0, 1000, size=(4 * n, 2))
    pts = pts[~((np.abs(pts - 500) < 160).all(axis=1))][:n]
    zone = Airspace(
        zones=(Polygon([(350, 350), (650, 350), (650, 650), (350, 650)]),),
        region=box(-50, -50, 1050, 1050),
    )
    return Instance(pts, 0, 10.0, [900.0], wind=(3.0, -1.0), airspace=zone, waypoint_time=2.0)


def test_the_cost_matrix_in_blocks_is_the_one_of_every_leg_at_once(monkeypatch) -> None:
    from swarmsearch import instance as inst_mod

    inst = _zoned(60, 1)
    whole = inst.leg_times(inst.coords[:, None, :], inst.coords[None, :, :], 0)
    whole += inst.waypoint_time
    whole[:, inst.source] -= inst.waypoint_time
    np.fill_diagonal(whole, 0.0)
    monkeypatch.setattr(inst_mod, "MATRIX_BLOCK", 7 * inst.n)  # blocks of 7 rows
    assert np.isfinite(whole).all() and (whole[1:, 1:] > 0).sum() > 0.9 * 59 * 59
    np.testing.assert_array_equal(inst.cost_matrix(0), whole)


def test_a_cost_matrix_past_its_deadline_is_given_up_and_not_kept() -> None:
    inst = _zoned(60, 2)
    asked = []
    with pytest.raises(TimeoutError, match="given up 0% done"):
        inst.cost_matrix(0, give_up=lambda: asked.append(1) or True)
    assert asked == [1]
    assert not inst.has_cost_matrix(0)
    assert inst.cost_matrix(0).shape == (60, 60) and inst.has_cost_matrix(0)


def test_a_matrix_slower_than_its_estimate_makes_the_set_up_give_up(monkeypatch) -> None:
    """The estimate said "in time" (patched to 0 s); the deadline had passed: the set-up
    stops at the matrix's first block instead of computing it all (the old code built
    the whole matrix, then found itself late)."""
    import time

    inst = generators.random(900, 3000, 3000, n_uavs=2, rng=4, budget_min=900, budget_max=900)
    monkeypatch.setattr(sw, "_matrix_seconds", lambda instance: 0.0)
    weights = sw._node_weights(inst, every_node=False)
    budgets = np.array(inst.budgets, dtype=np.float64)
    assert sw._setup(inst, weights, budgets, time.perf_counter() - 0.01) is None
    assert not inst.has_cost_matrix(0)
    # without a deadline the same set-up completes
    assert sw._setup(inst, weights, budgets, None) is not None and inst.has_cost_matrix(0)
