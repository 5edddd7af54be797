"""``swarm``: an anytime ruin-and-recreate local search for the multi-UAV coverage problem.

The problem is the Team Orienteering Problem with one budget per UAV and optional start
nodes: K paths, path ``k`` from ``starts[k]`` to the source within ``B(k)`` seconds,
maximising the total score of the distinct nodes visited.

Design
------
1. **Construction.** Three seeds are built and each is improved by the local search
   below: the paper's GB and DP tours, and a greedy insertion from empty tours
   (repeatedly insert the unvisited node with the best score per added second). The best
   seed starts the search, so ``swarm`` is never worse than the best of GB and DP.
2. **Local search** (:func:`~swarmsearch.planners._swarm_kernels.local_search`), repeated
   until no move applies: greedy insertion of unvisited nodes; *replace* (an unvisited
   node takes a visited one's place when it scores more, or as much for less time);
   intra-tour 2-opt; or-opt of segments of 1-3 nodes within and between tours;
   inter-tour swap; and 2-opt* (two tours exchange their tails, which is always valid
   since all tours end at the source). The shortening moves minimise total flight time,
   which frees budget for the next insertions.
3. **Iterated local search.** Each iteration ruins the current solution and recreates
   it, then runs the local search. Ruin (1 to ``min(30, max(8, n/4))`` nodes, at most
   40 % of the visited ones, at least 8): strings of consecutive nodes near a random node
   (SISR-style), random nodes, the worst nodes (least score per second saved, noisy), or
   a whole tour. Recreate: on weighted instances often first one random unvisited node
   (which leads tours into regions the greedy ratio avoids), then greedy insertion by
   ``score ** a`` per added second with ``a`` uniform in [1, 2] and multiplicative noise.
   A candidate that beats the best solution (more score, or as much in less time)
   becomes the best and the current solution, whatever its extra flight time. Any other
   replaces the current solution under a simulated-annealing test on
   ``weight * score - time`` (a node of mean score is worth two nearest-neighbour
   flights), cooling linearly from ``TEMPERATURE`` (higher for unequal scores); after
   ``RESTART`` iterations without a new best the search restarts from the best. The
   best solution, ranked by score then time, is what is returned.
4. **Neighbour lists.** Every move joins a node to one of its ``k`` nearest neighbours
   (``k = 30``; 60 up to 200 nodes), and every move is evaluated in O(1) from prefix
   times, so a pass costs O(n k). The kernels (:mod:`swarmsearch.planners._swarm_kernels`)
   are numba-compiled with ``cache=True``: the first call in a fresh environment compiles
   them (several seconds, once; see :func:`warmup`), later processes load the cache.

Objectives: ``coverage`` (default) maximises score. ``total-time`` and ``makespan`` must
cover every node: a coverage search with unit scores runs until it visits every node,
then ``total-time`` keeps searching on total time with full coverage required, and
``makespan`` bisects on a common cap on the tour times (each probe warm-starts from the
best plan cut down to the cap). If no plan covering everything is found — provably
impossible when some node is out of every UAV's reach — they raise
:class:`~swarmsearch.errors.InfeasibleError`, or with ``fallback=True`` return the
maximum-coverage plan and say so in ``info``.

Time limit: the clock is checked after every local-search round of the seeds and
between batches of iterations (sized to about a fifth of the time left from a cautious
per-iteration estimate), so the run ends within a few per cent of ``time_limit`` plus
the fixed set-up (cost matrix, neighbour lists, GB/DP: ~0.05 s on 600 nodes).

Determinism: with ``iterations`` the search runs exactly that many iterations (per search
phase) in fixed batches whose random seeds come from ``rng``, so the plan depends only on
the seed; with a time limit alone it depends on the machine's speed.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from typing import Any

import numpy as np

from swarmsearch.errors import InfeasibleError, UnsupportedError
from swarmsearch.instance import DENSE_LIMIT, Instance
from swarmsearch.planners import _swarm_kernels as kern
from swarmsearch.planners.greedy import dual_path, greedy_best
from swarmsearch.planners.registry import Output, register

logger = logging.getLogger("swarmsearch")

OBJECTIVES = ("coverage", "total-time", "makespan")

#: Neighbour-list length, and on instances of at most ``INSERTION_SEED_NODES`` nodes.
NEIGHBOURS, SMALL_NEIGHBOURS = 30, 60
#: Iterations per numba call when ``iterations`` is given (the determinism unit).
BATCH = 8
#: Largest number of nodes removed by one ruin step, and the longest removed string.
MAX_REMOVE, MAX_STRING = 30, 10
#: Largest share of the visited nodes removed by one ruin step.
RUIN_FRACTION = 0.4
#: Probabilities of random and of worst removal (else string removal) in a ruin step.
P_RANDOM, P_WORST = 0.25, 0.15
#: Probability that a ruin step empties a whole tour instead (equal scores, unequal
#: scores), and the longest tour so emptied (in multiples of the largest ruin size).
P_TOUR, TOUR_RUIN = (0.0, 0.3), 3.0
#: Iterations without a new best after which the search restarts from the best.
RESTART = 300
#: Probability that recreate starts by inserting a random unvisited node (equal scores,
#: unequal scores): on weighted instances it leads the tours into new regions.
P_SEED = (0.0, 0.6)
#: Range of the score exponent of the recreate step's insertion ratio (score**a / time).
ALPHA = (1.0, 2.0)
#: Random spread of the insertion ratios during recreate.
NOISE = 0.2
#: Starting temperature of the acceptance test, in nearest-neighbour flights, for equal
#: scores and for unequal scores (weighted instances need more diversification).
TEMPERATURE = (0.5, 4.0)
#: Largest number of local-search rounds after a ruin step.
MAX_ROUNDS = 50
#: Greedy insertion from empty tours is a seed up to this many nodes (it costs O(n^2 k)).
INSERTION_SEED_NODES = 200
#: Makespan bisection: at most this many probes.
MAKESPAN_PROBES = 8

State = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


@dataclasses.dataclass
class _Context:
    """The numba problem tuple plus the scales the search needs."""

    instance: Instance
    budgets: np.ndarray
    weights: np.ndarray
    pb: tuple[Any, ...]
    buf: np.ndarray
    nn: float
    weight: float
    params: np.ndarray
    stats: np.ndarray

    @property
    def weighted(self) -> bool:
        """Whether the nodes that count have unequal scores."""
        counted = self.weights[self.weights > 0]
        return bool(counted.size and counted.min() < counted.max())

    @property
    def full(self) -> float:
        """Score of visiting every node that counts."""
        return float(self.weights.sum())


def _neighbours(cost: np.ndarray, k: int) -> np.ndarray:
    """The ``k`` nearest other nodes of every node, nearest first (ties by index)."""
    n = len(cost)
    if k == 0:
        return np.zeros((n, 0), dtype=np.int64)
    masked = cost.copy()
    np.fill_diagonal(masked, np.inf)
    cand = np.argpartition(masked, k - 1, axis=1)[:, :k]
    rows = np.arange(n)[:, None]
    order = np.lexsort((cand, masked[rows, cand]), axis=1)
    return np.ascontiguousarray(cand[rows, order], dtype=np.int64)


def _context(instance: Instance, weights: np.ndarray, budgets: np.ndarray) -> _Context:
    cost = np.array(instance.cost_matrix(), dtype=np.float64)
    k = SMALL_NEIGHBOURS if instance.n <= INSERTION_SEED_NODES else NEIGHBOURS
    nb = _neighbours(cost, min(k, instance.n - 1))
    starts = np.array(instance.starts, dtype=np.int64)
    flags = np.ones(instance.n, dtype=np.uint8)
    pb = (cost, budgets, nb, weights, starts, np.int64(instance.source), flags, flags.copy())
    nearest = cost[np.arange(instance.n), nb[:, 0]] if nb.shape[1] else np.zeros(1)
    positive = cost[cost > 0]
    nn = float(max(np.median(nearest), 1e-3 * (positive.mean() if positive.size else 1.0), 1e-9))
    counted = weights[weights > 0]
    mean_weight = float(counted.mean()) if counted.size else 1.0
    weighted = int(bool(counted.size and counted.min() < counted.max()))
    max_remove = min(MAX_REMOVE, max(8, instance.n // 4))
    params = np.array(
        [max_remove, MAX_STRING, NOISE, 1e-3 * nn, MAX_ROUNDS, RUIN_FRACTION, P_RANDOM, P_WORST,
         RESTART, ALPHA[0], ALPHA[1], P_TOUR[weighted], TOUR_RUIN * max_remove,
         P_SEED[weighted]],
        dtype=np.float64,
    )  # fmt: skip
    return _Context(
        instance=instance,
        budgets=budgets,
        weights=weights,
        pb=pb,
        buf=np.zeros(instance.n + 2, dtype=np.int64),
        nn=nn,
        weight=2.0 * nn / mean_weight,
        params=params,
        stats=np.zeros(1, dtype=np.int64),
    )


def _node_weights(instance: Instance, every_node: bool) -> np.ndarray:
    weights = np.ones(instance.n) if every_node else np.array(instance.scores, dtype=np.float64)
    weights[instance.source] = 0.0
    weights[list(instance.starts)] = 0.0
    return weights


# -- state <-> tours ----------------------------------------------------------------------
def _state(ctx: _Context, tours: list[list[int]]) -> State:
    inst = ctx.instance
    k, m = inst.n_uavs, inst.n + 2
    st: State = (
        np.zeros((k, m), dtype=np.int64),
        np.zeros(k, dtype=np.int64),
        np.zeros(k, dtype=np.float64),
        np.zeros((k, m), dtype=np.float64),
        np.full(inst.n, -1, dtype=np.int64),
        np.zeros(inst.n, dtype=np.int64),
    )
    st[4][inst.source] = -2
    st[4][list(inst.starts)] = -2
    for q, tour in enumerate(tours):
        st[0][q, : len(tour)] = tour
        st[1][q] = len(tour)
        kern.refresh(st, ctx.pb, q)
    return st


def _empty_tours(instance: Instance) -> list[list[int]]:
    return [[start, instance.source] for start in instance.starts]


def _tours(st: State) -> list[list[int]]:
    return [st[0][k, : st[1][k]].tolist() for k in range(len(st[1]))]


def _copy(st: State) -> State:
    return tuple(a.copy() for a in st)  # type: ignore[return-value]


def _rank(ctx: _Context, st: State) -> tuple[float, float]:
    return kern.score_of(st, ctx.pb), kern.time_of(st)


# -- search ---------------------------------------------------------------------------------
def _settle(ctx: _Context, st: State, deadline: float | None) -> None:
    """Local search on every node of ``st``; with a ``deadline``, checked after every round."""
    kern.mark_all(ctx.pb)
    if deadline is None:
        kern.local_search(st, ctx.pb, ctx.buf, ctx.params[3], MAX_ROUNDS)
        return
    for _ in range(MAX_ROUNDS):
        if kern.local_search(st, ctx.pb, ctx.buf, ctx.params[3], 1) == 0:
            return
        if time.perf_counter() >= deadline:
            return


def _polish(ctx: _Context, tours: list[list[int]], deadline: float | None) -> State:
    st = _state(ctx, tours)
    _settle(ctx, st, deadline)
    return st


def _seeded(ctx: _Context, rng: np.random.Generator, stop: _Budget) -> tuple[State, str]:
    """The best of GB, DP and (on small instances) greedy insertion after local search.

    The seeds are polished best first; with a time limit alone, the clock is checked after
    every local-search round, and the other seeds are skipped once a quarter of it is spent.
    """
    inst = ctx.instance
    view = inst if tuple(ctx.budgets) == inst.budgets else inst.replace(budgets=ctx.budgets)
    seeds = {
        "gb": _state(ctx, greedy_best(view, rng=rng, time_limit=None).tours),
        "dp": _state(ctx, dual_path(view, rng=rng, time_limit=None).tours),
    }
    if inst.n <= INSERTION_SEED_NODES:
        seeds["insertion"] = _state(ctx, _empty_tours(inst))
    order = sorted(seeds, key=lambda s: (-kern.score_of(seeds[s], ctx.pb), kern.time_of(seeds[s])))
    began = time.perf_counter()
    quarter = began + 0.25 * (stop.deadline - began)
    best: State | None = None
    name = ""
    for label in order:
        if best is not None and stop.iterations is None and time.perf_counter() > quarter:
            break
        st = seeds[label]
        _settle(ctx, st, None if stop.iterations is not None else stop.deadline)
        if best is None or kern.better(*_rank(ctx, st), *_rank(ctx, best)):
            best, name = st, label
    assert best is not None
    return best, name


@dataclasses.dataclass
class _Budget:
    """When a search phase stops: after ``iterations`` or at ``deadline``."""

    iterations: int | None
    deadline: float


def _improve(
    ctx: _Context,
    best: State,
    rng: np.random.Generator,
    stop: _Budget,
    *,
    need: float = -np.inf,
    temp0: float | None = None,
    target: float | None = None,
) -> int:
    """Iterated local search from ``best`` (updated in place); returns the iterations run."""
    cur, cand = _copy(best), _copy(best)
    ctx.stats[:] = 0
    if temp0 is None:
        temp0 = TEMPERATURE[ctx.weighted] * ctx.nn
    began = time.perf_counter()
    span = max(stop.deadline - began, 1e-9)
    done, per_iter = 0, 0.0
    while target is None or kern.score_of(best, ctx.pb) < target:
        if stop.iterations is not None:
            if done >= stop.iterations:
                break
            batch = min(BATCH, stop.iterations - done)
            frac = done / stop.iterations
        else:
            left = stop.deadline - time.perf_counter()
            # stop when the next iteration would probably end after the deadline
            if left <= 0.5 * per_iter:
                break
            frac = 1.0 - left / span
            batch = 1 if per_iter <= 0 else int(np.clip(0.2 * left / per_iter, 1, 64))
        seed = int(rng.integers(0, 2**32 - 1))
        tick = time.perf_counter()
        kern.ils_batch(
            cur, best, cand, ctx.pb, ctx.buf, batch, seed,
            temp0 * (1.0 - frac), ctx.weight, need, ctx.params, ctx.stats,
        )  # fmt: skip
        # a cautious estimate: the slowest recent iterations count most
        per_iter = max((time.perf_counter() - tick) / batch, 0.7 * per_iter)
        done += batch
    return done


def _cut_to_caps(ctx: _Context, tours: list[list[int]]) -> list[list[int]]:
    """Drop the last visits of every tour longer than its (capped) budget."""
    out = []
    for k, tour in enumerate(tours):
        tour = list(tour)
        while len(tour) > 2 and ctx.instance.path_time(tour) > ctx.budgets[k]:
            del tour[-2]
        out.append(tour)
    return out


def _unreachable(instance: Instance, budgets: np.ndarray) -> list[int]:
    """Nodes no UAV can visit and still get home (they make full coverage impossible)."""
    cost = instance.cost_matrix()
    s = instance.source
    via = np.array([cost[start] + cost[:, s] for start in instance.starts])
    reachable = np.asarray((via <= budgets[:, None]).any(axis=0), dtype=bool)
    reachable[s] = True
    reachable[list(instance.starts)] = True
    return np.flatnonzero(~reachable).tolist()


# -- the planner ------------------------------------------------------------------------------
def _deadline(time_limit: float | None, share: float, began: float) -> float:
    return began + share * (time_limit if time_limit is not None else 0.0)


@register(
    "swarm",
    "ruin-and-recreate local search (anytime; seeded by GB/DP; maximises score)",
    starts=True,
    scores=True,
    time_limit=True,
    default_time_limit=0.5,
    max_nodes=DENSE_LIMIT,
    options=("objective", "iterations", "fallback"),
    # The kernels' 2-opt and or-opt moves assume a leg takes as long both ways, and
    # they read one cost matrix for the whole fleet.
    asymmetric=False,
    mixed_speeds=False,
)
def swarm(
    instance: Instance,
    *,
    rng: np.random.Generator,
    time_limit: float | None,
    objective: str = "coverage",
    iterations: int | None = None,
    fallback: bool = False,
    **_: Any,
) -> Output:
    """Plan with the iterated local search described in the module docstring.

    Parameters
    ----------
    instance
        The problem (budgets already reduced by any reserve).
    rng
        Source of the per-batch seeds.
    time_limit
        Seconds of search (ignored when ``iterations`` is given).
    objective
        ``coverage`` (maximise score), ``total-time`` or ``makespan`` (cover every node
        and minimise the total, or the longest, tour time).
    iterations
        Run exactly this many iterations per search phase, whatever the time.
    fallback
        For the cover-all objectives: return the maximum coverage instead of raising
        when no plan covering every node is found.

    Raises
    ------
    InfeasibleError
        Cover-all objective, no full-coverage plan found and ``fallback`` not set.
    """
    if objective not in OBJECTIVES:
        choices = ", ".join(OBJECTIVES)
        raise UnsupportedError(f"objective: must be one of {choices}, got {objective!r}")
    if iterations is not None and (isinstance(iterations, bool) or int(iterations) < 0):
        raise UnsupportedError(f"iterations: must be a non-negative integer, got {iterations!r}")
    iterations = None if iterations is None else int(iterations)
    began = time.perf_counter()
    budgets = np.array(instance.budgets, dtype=np.float64)
    if objective == "coverage":
        ctx = _context(instance, _node_weights(instance, every_node=False), budgets)
        stop = _Budget(iterations, _deadline(time_limit, 1.0, began))
        best, seed = _seeded(ctx, rng, stop)
        done = _improve(ctx, best, rng, stop, target=ctx.full)
        return Output(_tours(best), {"objective": objective, "seed": seed, "iterations": done})
    return _cover_all(instance, rng, time_limit, objective, iterations, fallback, began)


def _cover_all(
    instance: Instance,
    rng: np.random.Generator,
    time_limit: float | None,
    objective: str,
    iterations: int | None,
    fallback: bool,
    began: float,
) -> Output:
    budgets = np.array(instance.budgets, dtype=np.float64)
    ctx = _context(instance, _node_weights(instance, every_node=True), budgets)
    info: dict[str, Any] = {"objective": objective}
    lost = _unreachable(instance, budgets)
    stop = _Budget(iterations, _deadline(time_limit, 0.4, began))
    best, info["seed"] = _seeded(ctx, rng, stop)
    if not lost:
        info["iterations"] = _improve(ctx, best, rng, stop, target=ctx.full)
    covered = kern.score_of(best, ctx.pb)
    if covered < ctx.full:
        missing = round(ctx.full - covered)
        why = (
            f"node {lost[0]} is out of every UAV's reach ({len(lost)} such nodes)"
            if lost
            else "none was found within the search limit; it may be impossible"
        )
        if not fallback:
            raise InfeasibleError(
                f"{objective}: no plan covers every node: {why}; the best plan misses "
                f"{missing} of {int(ctx.full)} nodes (pass fallback=True for maximum coverage)"
            )
        info.update(fallback=True, status=f"full coverage impossible: {why}; maximum coverage")
        _improve(ctx, best, rng, _Budget(iterations, _deadline(time_limit, 1.0, began)))
        return Output(_tours(best), info)
    if objective == "total-time":
        stop = _Budget(iterations, _deadline(time_limit, 1.0, began))
        info["iterations"] += _improve(ctx, best, rng, stop, need=ctx.full, temp0=0.2 * ctx.nn)
        return Output(_tours(best), info)
    tours = _bisect_makespan(ctx, _tours(best), rng, time_limit, iterations, began)
    info["makespan"] = max(instance.path_time(t) for t in tours)
    return Output(tours, info)


def _bisect_makespan(
    ctx: _Context,
    tours: list[list[int]],
    rng: np.random.Generator,
    time_limit: float | None,
    iterations: int | None,
    began: float,
) -> list[list[int]]:
    """Lower a common cap on the tour times while a full-coverage plan still fits."""
    inst = ctx.instance
    cost = inst.cost_matrix()
    s = inst.source
    counted = np.flatnonzero(ctx.weights > 0)
    low = max(cost[start, s] for start in inst.starts)
    if len(counted):
        reach = np.min([cost[start, counted] + cost[counted, s] for start in inst.starts], axis=0)
        low = max(low, float(reach.max()))
    high = max(inst.path_time(t) for t in tours)
    for probe in range(MAKESPAN_PROBES):
        if high - low <= 1e-3 * high:
            break
        share = 0.4 + 0.6 * (probe + 1) / MAKESPAN_PROBES
        if iterations is None and time.perf_counter() >= _deadline(time_limit, share, began):
            break
        cap = 0.5 * (low + high)
        probe_ctx = _context(inst, ctx.weights, np.minimum(ctx.budgets, cap))
        stop = _Budget(iterations, _deadline(time_limit, share, began))
        cap_deadline = None if iterations is not None else stop.deadline
        st = _polish(probe_ctx, _cut_to_caps(probe_ctx, tours), cap_deadline)
        _improve(probe_ctx, st, rng, stop, target=probe_ctx.full)
        if kern.score_of(st, probe_ctx.pb) >= probe_ctx.full:
            tours = _tours(st)
            high = max(inst.path_time(t) for t in tours)
        else:
            low = cap
    return tours


def warmup() -> None:
    """Compile (or load from numba's cache) the kernels on a tiny instance."""
    inst = Instance([[0, 0], [1, 0], [0, 1], [1, 1]], source=0, speed=1.0, budgets=[3.0, 3.0])
    swarm(inst, rng=np.random.default_rng(0), time_limit=None, iterations=BATCH)
