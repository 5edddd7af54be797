"""Numba kernels of the ``swarm`` planner: moves, local search and the ILS loop.

The search state is a tuple ``st = (tours, lens, times, cum, tour_of, pos, rcum, psum, xcum)``:

* ``tours[k, :lens[k]]`` is tour ``k`` from its start node to the source;
* ``times[k]`` its flight time and ``cum[k, p]`` the time from the start to position ``p``
  (UAV ``k``'s own arc costs);
* ``tour_of[v]`` the tour holding node ``v`` (``-1`` unvisited, ``-2`` fixed: the source and
  the start nodes, which are never moved) and ``pos[v]`` its position there;
* ``rcum[k, p]`` the time of the first ``p`` arcs of tour ``k`` flown backwards
  (``sum c[t_q, t_{q-1}]``): with ``cum`` it prices a reversed segment in O(1) when legs
  are asymmetric (wind, or the waypoint overhead, which the source does not have);
* ``psum[k, p]`` the score at positions ``0 .. p`` of tour ``k`` (what follows ``p`` is how
  much score a delay at ``p`` postpones: the latency objective's insertion cost);
* ``xcum[c, k, p]`` like ``cum`` but in UAV class ``c``'s arc costs (only with more than one
  class: a tail exchanged between UAVs of different speeds is priced in the new owner's
  costs).

The problem is a tuple
``pb = (cost, budgets, nb, score, starts, source, dirty, mark, cls, label, clock, rptr,
ridx, changed, freed, slot, home, hubs, hub_cols)``:
the stack of dense arc-cost matrices, one per UAV class (``cost[cls[k], i, j]`` is UAV
``k``'s cost of arc ``(i, j)``, asymmetric in wind), the budgets, the ``k`` nearest
neighbours of every node (sorted), the score that is maximised (0 for nodes that do not
count), the start node of each UAV, the source, two scratch flag arrays for the don't-look
bits (a local-search round only examines the ``dirty`` nodes, and every applied move
``mark``s the nodes whose tour neighbours changed, which become the dirty nodes of the
next round), each UAV's class, each node's cluster label (:func:`ruin_cluster`,
:func:`seed_insert`), the deadline's clock (:func:`new_clock`), and the granular
candidate sets' bookkeeping (:func:`candidates`; empty ``rptr``: off, every unvisited node
is examined): the reverse neighbour lists (``ridx[rptr[v]:rptr[v + 1]]`` are the nodes
with ``v`` in their list), per pass (:data:`INS`, :data:`REP`, :data:`EXC`) the tours
changed and the nodes freed since that pass last ran, a scratch array of -1, and each
class's arc costs into the source (``home[c, v] = cost[c, v, source]``, contiguous), and
the hubs (nodes in very many lists: the bridges into a small cluster near the source):
``hubs[v]`` the index of ``v``'s column in ``hub_cols[c]`` (-1: not a hub).

The deadline: the kernels count their work in units (about one node examined by a
move pass, or 16 positions of a tour rewritten) and read the clock every
``CHECK_UNITS`` units (numba has no clock of its own: an object-mode call to
``time.perf_counter``, ~1-3 us, ~0.3 % of the time between reads). Once the deadline
has passed, every kernel returns at its next check with a valid state: a move is applied
whole or not at all, and an iteration of :func:`ils_batch` cut short is dropped.

Threads: every kernel releases the GIL (``nogil=True``), so ``swarm``'s parallel chains
run on as many cores. A chain owns ``budgets`` (the overfill raises them), ``dirty``,
``mark``, ``clock``, ``changed``, ``freed`` and ``slot`` (all written) and shares the rest
(read only). numba's ``np.random`` state is per thread, and :func:`ils_batch` seeds it
at the start of every batch.

Every move is evaluated in O(1) from ``cost``, ``cum`` and ``rcum``; candidate moves come
from the neighbour lists, so a pass over all nodes costs O(n k); with granular candidate
sets on (above ``swarm.GRANULAR_NODES``), the passes over the unvisited nodes examine only
those next to the tours changed since they last ran (:func:`candidates`). A move is applied by
rewriting the tours it touches and recomputing their times from scratch (O(tour length)),
so no rounding error accumulates: the budget test ``times[k] <= budgets[k]`` is exact in
our sums.

The hot loops price their candidate moves inline, with no function call per node or per
place: a numba call that takes arrays (or the state tuples) pays for every array it
passes, and per priced move that cost ten times the move's arithmetic (an all-dirty
relocation pass on 600 nodes: 2.5 ms with a call per target, 0.25 ms written out;
insertions are priced in batches by :func:`price_nodes`). Small helpers are called per
applied move, which is rare, or once per pass.
"""

# numba kernels can only use numba's own legacy np.random state (seeded per batch):
# ruff: noqa: NPY002
from __future__ import annotations

import math
import time
import warnings

import numpy as np
from numba import njit, objmode
from numba.core.errors import NumbaWarning

# every kernel releases the GIL (nogil=True: parallel search chains, swarm._improve_chains);
# the clock read in out_of_time is an object-mode block, which takes it back for those few
# microseconds, as intended: numba's warning about it on every compile is noise
warnings.filterwarnings(
    "ignore", "Code running in object mode won't allow parallel execution", NumbaWarning
)

#: Smallest time change counted as an improvement (seconds).
EPS = 1e-9
#: Or-opt of segments of 2-3 nodes tries only the first SEGMENT_NEIGHBOURS of the
#: neighbour list (and what follows the first LIST_NEIGHBOURS, which is swarm.NEIGHBOURS:
#: the bridges between clusters, or the rest of the longer lists of small instances);
#: single nodes try all.
#: Hard 600-node fields, 8 instances x 2 seeds @3 s: 3,538 -> 3,592 nodes (25 % more
#: iterations); TOP p4.3/p4.4 and the clustered fields level.
SEGMENT_NEIGHBOURS, LIST_NEIGHBOURS = 12, 20
#: The 2-for-1 exchange (:func:`exchange_pass`) pairs the EXCHANGE_IN unvisited nodes of
#: most score per second of detour into a tour and drops one of its EXCHANGE_OUT visited
#: nodes of least score per second saved.
EXCHANGE_IN, EXCHANGE_OUT = 8, 6
#: Work units between two reads of the clock (a unit is about one node examined by a
#: move pass; the most CPU time measured between two reads: 3-16 ms on 200-5,000 nodes,
#: ``benchmarks/results/clock.md``).
CHECK_UNITS = 2000.0
#: The clock array: the deadline (``time.perf_counter`` seconds, inf: none), the units
#: left before the next read, whether the deadline was seen passed (1.0), the last read,
#: the longest time between two reads, the reads and the units counted so far, and the
#: thread's CPU time at the last read and the most of it between two reads (the work of
#: the longest stretch, whatever the load: ``benchmarks/bench_clock.py``).
DEADLINE, LEFT, STOPPED, LAST, GAP, READS, UNITS, CPU_LAST, CPU_GAP = range(9)
#: The passes that keep granular candidate sets (rows of ``pb[13]`` and ``pb[14]``):
#: insertion, replacement, the 2-for-1 exchange.
INS, REP, EXC = range(3)


def new_clock(left: float | None = None) -> np.ndarray:
    """A clock array (``pb[10]``) armed to stop in ``left`` seconds (``None``: never)."""
    clock = np.zeros(9)
    arm(clock, left)
    return clock


def arm(clock: np.ndarray, left: float | None) -> None:
    """Stop in ``left`` seconds from now (``None``: never); read the clock at the next check.

    (Seconds left, not a deadline: the caller's clock need not be this module's.)
    """
    now = time.perf_counter()
    clock[DEADLINE] = math.inf if left is None else now + left
    clock[LEFT] = 0.0
    clock[STOPPED] = 0.0
    clock[LAST] = now
    clock[CPU_LAST] = time.thread_time()


@njit(cache=True, nogil=True)
def tick(clock, units):
    """Count ``units`` of work done (the next :func:`out_of_time` reads the clock if due)."""
    clock[UNITS] += units
    clock[LEFT] -= units


@njit(cache=True, nogil=True)
def out_of_time(clock, units):
    """Count ``units`` of work; whether the deadline has passed (read every CHECK_UNITS)."""
    clock[UNITS] += units
    if clock[STOPPED] != 0.0:
        return True
    clock[LEFT] -= units
    if clock[LEFT] > 0.0:
        return False
    clock[LEFT] = CHECK_UNITS
    if clock[DEADLINE] == np.inf:
        return False
    with objmode(now="float64", cpu="float64"):
        now = time.perf_counter()
        cpu = time.thread_time()
    clock[GAP] = max(clock[GAP], now - clock[LAST])
    clock[LAST] = now
    clock[CPU_GAP] = max(clock[CPU_GAP], cpu - clock[CPU_LAST])
    clock[CPU_LAST] = cpu
    clock[READS] += 1.0
    if now >= clock[DEADLINE]:
        clock[STOPPED] = 1.0
        return True
    return False


# -- state bookkeeping ---------------------------------------------------------------------
@njit(cache=True, nogil=True)
def refresh(st, pb, k):
    """Recompute ``times``, ``cum``, ``tour_of`` and ``pos`` of tour ``k``."""
    tours, lens, times, cum, tour_of, pos, rcum, psum, xcum = st
    cost, score = pb[0], pb[3]
    g = pb[8][k]
    length = lens[k]
    tick(pb[10], length * cost.shape[0] / 16.0)
    pb[13][:, k] = 1  # changed, for the granular candidate sets
    t = 0.0
    r = 0.0
    sc = score[tours[k, 0]]
    cum[k, 0] = 0.0
    rcum[k, 0] = 0.0
    psum[k, 0] = sc
    a = tours[k, 0]
    for p in range(1, length):
        b = tours[k, p]
        t += cost[g, a, b]
        r += cost[g, b, a]
        sc += score[b]
        cum[k, p] = t
        rcum[k, p] = r
        psum[k, p] = sc
        tour_of[b] = k
        pos[b] = p
        a = b
    times[k] = t
    # the source (and a start node) are fixed, not on the tour in tour_of
    s = tours[k, length - 1]
    tour_of[s] = -2
    n_cls = cost.shape[0]
    if n_cls > 1:
        for h in range(n_cls):
            t = 0.0
            xcum[h, k, 0] = 0.0
            for p in range(1, length):
                t += cost[h, tours[k, p - 1], tours[k, p]]
                xcum[h, k, p] = t


@njit(cache=True, nogil=True)
def mark_around(st, pb, k, p):
    """Mark the nodes at positions ``p - 1 .. p + 1`` of tour ``k`` for the next round."""
    tours, lens = st[0], st[1]
    mark = pb[7]
    for q in range(max(0, p - 1), min(lens[k], p + 2)):
        mark[tours[k, q]] = 1


@njit(cache=True, nogil=True)
def copy_state(src, dst):
    """Copy state ``src`` into state ``dst``.

    The per-position arrays only up to each tour's length (nothing reads past it): on
    10,000 nodes and 10 tours a whole copy moved 3.4 MB per iteration.
    """
    lens = src[1]
    dst[1][...] = lens
    dst[2][...] = src[2]
    dst[4][...] = src[4]
    dst[5][...] = src[5]
    for k in range(len(lens)):
        m = lens[k]
        dst[0][k, :m] = src[0][k, :m]
        dst[3][k, :m] = src[3][k, :m]
        dst[6][k, :m] = src[6][k, :m]
        dst[7][k, :m] = src[7][k, :m]
        for h in range(src[8].shape[0]):
            dst[8][h, k, :m] = src[8][h, k, :m]


@njit(cache=True, nogil=True)
def score_of(st, pb):
    """Total score of the nodes on the tours (fixed nodes excluded)."""
    tour_of = st[4]
    score = pb[3]
    out = 0.0
    for v in range(len(tour_of)):
        if tour_of[v] >= 0:
            out += score[v]
    return out


@njit(cache=True, nogil=True)
def time_of(st):
    """Total flight time of the tours."""
    return st[2].sum()


@njit(cache=True, nogil=True)
def latency_of(st, pb, overhead):
    """Score-weighted mean arrival time over the visited nodes that count (0 if none).

    A node is reached ``overhead`` (the waypoint time) before its ``cum`` entry, which
    includes the overhead spent there.
    """
    tours, lens, cum = st[0], st[1], st[3]
    score = pb[3]
    total, weight = 0.0, 0.0
    for k in range(len(lens)):
        for p in range(1, lens[k] - 1):
            w = score[tours[k, p]]
            if w > 0.0:
                total += w * (cum[k, p] - overhead)
                weight += w
    return total / weight if weight > 0.0 else 0.0


@njit(cache=True, nogil=True)
def secondary_of(st, pb, mode, overhead):
    """The second key of the ranking: total flight time (mode 0) or mean latency (mode 1)."""
    if mode == 1:
        return latency_of(st, pb, overhead)
    return time_of(st)


@njit(cache=True, nogil=True)
def _insert_node(st, pb, k, p, v):
    tours, lens = st[0], st[1]
    for q in range(lens[k], p, -1):
        tours[k, q] = tours[k, q - 1]
    tours[k, p] = v
    lens[k] += 1
    refresh(st, pb, k)
    mark_around(st, pb, k, p)


@njit(cache=True, nogil=True)
def _remove_span(st, pb, k, lo, hi):
    """Remove positions ``lo..hi`` (inclusive) of tour ``k``; their nodes become unvisited."""
    tours, lens, tour_of = st[0], st[1], st[4]
    width = hi - lo + 1
    freed = pb[14]
    for p in range(lo, hi + 1):
        tour_of[tours[k, p]] = -1
        freed[:, tours[k, p]] = 1
    for p in range(lo, lens[k] - width):
        tours[k, p] = tours[k, p + width]
    lens[k] -= width
    refresh(st, pb, k)
    mark_around(st, pb, k, lo)


@njit(cache=True, nogil=True)
def best_insertion(st, pb, u, lat=0.0):
    """Cheapest feasible insertion of ``u`` next to one of its neighbours: (cost, tour, pos).

    The cost is the added flight time, or with ``lat > 0`` the added score-weighted arrival
    times (times ``lat``); (inf, -1, -1) where ``u`` fits nowhere (:func:`price_nodes`).
    """
    free = np.array([u], dtype=np.int64)
    todo = np.zeros(1, dtype=np.int64)
    ratio, added = np.empty(1), np.empty(1)
    where, at = np.empty(1, dtype=np.int64), np.empty(1, dtype=np.int64)
    price_nodes(st, pb, free, todo, 1, 1.0, 1.0, lat, ratio, added, where, at, False)
    return added[0], where[0], at[0]


@njit(cache=True, nogil=True)
def price_nodes(st, pb, free, todo, n_todo, alpha, ratio_eps, lat, ratio, added, where, at,
                check):  # fmt: skip
    """Price the cheapest feasible insertion of each node ``free[todo[t]]``, ``t < n_todo``.

    Into ``ratio``, ``added``, ``where``, ``at`` at index ``todo[t]``: the ratio ``score **
    alpha / (cost + ratio_eps)``, the cost, the tour and the position; ratio -1, cost inf
    and -1, -1 where the node fits nowhere. The cost is the added flight time, or with
    ``lat > 0`` the added score-weighted arrival times (times ``lat``): the node's own
    arrival, and the delay of every later node's arrival. The places, in order: the empty
    tours, then before and after each neighbour on a tour, and a tour's last or first
    place where the neighbour is the source or its start node (a repeated bridge once);
    the first of the cheapest is taken. With ``check``, the clock (``pb[10]``) is read
    after each node: returns False when the deadline passed (the rest not priced).

    (One call for many nodes, the places written out: a call per node or per place with
    the state's arrays took most of the recreate step, ~0.5 us a node on 600 nodes.)
    """
    tours, lens, times, cum, tour_of, pos, psum = st[0], st[1], st[2], st[3], st[4], st[5], st[7]
    cost, budgets, score, nb, starts, s, cls = pb[0], pb[1], pb[3], pb[2], pb[4], pb[5], pb[8]
    n_tours = len(lens)
    for t in range(n_todo):
        idx = todo[t]
        u = free[idx]
        bd, bk, bp = np.inf, -1, -1
        prev = -2
        for c in range(-1, nb.shape[1]):
            # c = -1: the empty tours; then the neighbours
            w = -1 if c < 0 else nb[u, c]
            if c >= 0:
                if w == prev:
                    continue  # a repeated bridge (:func:`swarm._bridges`): the same places
                prev = w
            on = 0 if c < 0 else tour_of[w]
            if on < 0 and on != -2:
                continue  # unvisited
            for q in range(n_tours):
                for side in range(2):
                    if c < 0:  # an empty tour's one place
                        if side or lens[q] != 2:
                            continue
                        k, p = q, 1
                    elif on >= 0:  # before, then after the neighbour, in its tour only
                        if q != on:
                            continue
                        k, p = q, pos[w] + side
                    else:  # the source (a tour's last place), a start node (its first)
                        if lens[q] <= 2:
                            continue
                        if side == 0:
                            if w != s:
                                continue
                            k, p = q, lens[q] - 1
                        else:
                            if w != starts[q]:
                                continue
                            k, p = q, 1
                    g = cls[k]
                    a, b = tours[k, p - 1], tours[k, p]
                    d = cost[g, a, u] + cost[g, u, b] - cost[g, a, b]
                    key = d
                    if lat > 0.0:
                        later = psum[k, lens[k] - 1] - psum[k, p - 1]
                        key = lat * (score[u] * (cum[k, p - 1] + cost[g, a, u]) + d * later)
                    if key < bd and times[k] + d <= budgets[k]:
                        bd, bk, bp = key, k, p
        added[idx], where[idx], at[idx] = bd, bk, bp
        if bk < 0:
            ratio[idx] = -1.0
        else:
            ratio[idx] = (score[u] if alpha == 1.0 else score[u] ** alpha) / (
                max(bd, 0.0) + ratio_eps
            )
        if check and out_of_time(pb[10], 1.0):
            return False
    return True


@njit(cache=True, nogil=True)
def candidates(st, pb, which, tours_on, empty_takes_all):
    """The unvisited nodes that count which pass ``which`` may move now (granular).

    The reference is the state at the last :func:`clear_changes` (or the pass's last run,
    which clears its own row of flags): a local optimum, where no unvisited node fits
    anywhere, and no replacement or exchange applies. A move of an unvisited node ``u``
    puts it next to one of its neighbours, and is priced from the neighbour's tour
    alone: if no neighbour of ``u`` lies on a tour with ``tours_on`` set (changed since),
    and ``u`` was unvisited then, its moves are what they were, none. So the candidates
    are the unvisited nodes in the reverse neighbour lists of the visits of those tours,
    and the nodes freed since; with ``empty_takes_all`` (insertion) and an empty tour,
    which takes any node, every unvisited node. The source and the start nodes are on
    every tour and, where the source is a cluster of its own, in every node's list (its
    bridges, ``swarm._bridges``): their reverse lists would make every unvisited node a
    candidate of every change. For insertion the places next to them, a tour's first and
    last, are priced for every unvisited node instead (:func:`_end_places`, contiguous
    reads): the nodes that fit there are candidates too. So with the hubs (``pb[17]``,
    visits in very many lists: where the source's cluster holds a few nodes, the nearest
    of them is every node's bridge): of a hub's reverse list only the nodes that fit next
    to it are candidates (:func:`_next_to_hub`, its column kept apart). (The replacement
    never moves a node next to the source; the replacement and the exchange skip the
    hubs' reverse lists.)
    Returns them sorted (the full scan's order) and their count; ``pb[15][v]`` is ``v``'s
    index among them (-1 for the others: :func:`release` restores it).
    """
    tours, lens, tour_of = st[0], st[1], st[4]
    score, rptr, ridx, freed, slot = pb[3], pb[11], pb[12], pb[14], pb[15]
    n = len(tour_of)
    out = np.empty(n, dtype=np.int64)
    m = 0
    full = False
    if empty_takes_all:
        for k in range(len(lens)):
            if lens[k] == 2:
                full = True
    if full:
        for v in range(n):
            if tour_of[v] == -1 and score[v] > 0.0:
                out[m] = v
                m += 1
    else:
        for v in range(n):
            if freed[which, v] and tour_of[v] == -1 and score[v] > 0.0:
                slot[v] = m
                out[m] = v
                m += 1
        for k in range(len(lens)):
            if not tours_on[k]:
                continue
            for p in range(1, lens[k] - 1):
                v = tours[k, p]
                hub = pb[17][v]
                for e in range(rptr[v], rptr[v + 1]):
                    u = ridx[e]
                    if tour_of[u] == -1 and score[u] > 0.0 and slot[u] < 0:
                        if hub >= 0 and not (
                            empty_takes_all and _next_to_hub(st, pb, k, p, hub, u)
                        ):
                            continue
                        slot[u] = m
                        out[m] = u
                        m += 1
            if empty_takes_all:
                m = _end_places(st, pb, k, lens[k] - 1, out, m)
                m = _end_places(st, pb, k, 1, out, m)
        out[:m].sort()
    tick(pb[10], (n + m) / 64.0)
    for idx in range(m):
        slot[out[idx]] = idx
    return out, m


@njit(cache=True, nogil=True)
def _end_places(st, pb, k, p, out, m):
    """Append to ``out[:m]`` the unvisited nodes that fit before position ``p`` of tour ``k``
    (its first or last place, next to a start node or the source); returns the new count.

    The arc into the source is read from ``pb[16]`` and the others from rows, so the scan
    over every node reads memory in order; the arc into the first visit, a column, only
    where a lower bound (the triangle inequality through the source) lets the node fit.
    """
    tours, lens, times, tour_of = st[0], st[1], st[2], st[4]
    cost, budgets, score, cls, slot = pb[0], pb[1], pb[3], pb[8], pb[15]
    if lens[k] < 3:
        return m
    g = cls[k]
    a, b = tours[k, p - 1], tours[k, p]
    room = budgets[k] - times[k] + cost[g, a, b]
    n = len(tour_of)
    tick(pb[10], n / 32.0)
    for u in range(n):
        if tour_of[u] != -1 or score[u] <= 0.0 or slot[u] >= 0:
            continue
        if _fits_end(pb, g, a, b, room, u):
            slot[u] = m
            out[m] = u
            m += 1
    return m


@njit(cache=True, nogil=True)
def _fits_end(pb, g, a, b, room, u):
    """Whether ``u`` between ``a`` and ``b`` (one of them the source or a start node) adds
    at most ``room`` to the arc (a, b)'s cost, in class ``g``'s costs."""
    return _fits_via(pb[0], g, pb[16][g], pb[5], a, b, room, u)


@njit(cache=True, nogil=True)
def _fits_via(cost, g, col, h, a, b, room, u):
    """Whether ``u`` between ``a`` and ``b`` adds at most ``room`` to the arc (a, b)'s cost,
    with ``col`` node ``h``'s column (``col[v] = cost[g, v, h]``): exact and read in order
    when ``b`` is ``h``; else ``c(u, b) >= c(u, h) - c(b, h)`` (the triangle inequality)
    skips the column read of ``b`` where even that bound does not fit."""
    room += 1e-9 * max(1.0, abs(room))  # a candidate too many is harmless, one too few not
    if b == h:
        return cost[g, a, u] + col[u] <= room
    if cost[g, a, u] + col[u] - col[b] > room:
        return False
    return cost[g, a, u] + cost[g, u, b] <= room


@njit(cache=True, nogil=True)
def _next_to_hub(st, pb, k, p, i, u):
    """Whether ``u`` fits next to hub ``i`` (``pb[17]``) at position ``p`` of tour ``k``:
    before or after it (its column ``pb[18][g, i]``)."""
    tours, times = st[0], st[2]
    cost, budgets, g = pb[0], pb[1], pb[8][k]
    col = pb[18][g, i]
    v, e, f = tours[k, p], tours[k, p - 1], tours[k, p + 1]
    slack = budgets[k] - times[k]
    if _fits_via(cost, g, col, v, e, v, slack + cost[g, e, v], u):
        return True
    return _fits_via(cost, g, col, v, v, f, slack + cost[g, v, f], u)


@njit(cache=True, nogil=True)
def release(pb, nodes, m):
    """Reset ``pb[15]`` of the first ``m`` ``nodes`` (a candidate list) to -1."""
    slot = pb[15]
    for idx in range(m):
        slot[nodes[idx]] = -1


@njit(cache=True, nogil=True)
def _insert_granular(st, pb, noise, ratio_eps, alpha, lat):
    """:func:`insert_all` over the granular candidates (:func:`candidates`) only.

    The same greedy as the full scan (with ``noise`` 0: the same insertions, ties to the
    lower node index), at O(candidates) per pick instead of O(unvisited x list length):
    the nodes an insertion between ``a`` and ``b`` gives new places are found in the
    reverse lists of ``a``, ``u`` and ``b`` (added to the candidates when they were not
    among them; the source and start nodes left out, as there); the rest as in
    :func:`insert_all`. A complete run clears the insertion
    flags: no unvisited node fits anywhere.
    """
    tours, times, tour_of = st[0], st[2], st[4]
    budgets, score, rptr, ridx, slot = pb[1], pb[3], pb[11], pb[12], pb[15]
    changed, freed, hubs = pb[13], pb[14], pb[17]
    n = len(tour_of)
    free, m = candidates(st, pb, INS, changed[INS], True)
    ratio = np.empty(n)
    added = np.empty(n)
    where = np.empty(n, dtype=np.int64)
    at = np.empty(n, dtype=np.int64)

    # the nodes to price after a pick, each once (:func:`price_nodes`, in one call)
    todo = np.arange(n)
    queued = np.zeros(n, dtype=np.bool_)
    clock = pb[10]
    if not price_nodes(st, pb, free, todo, m, alpha, ratio_eps, lat, ratio, added, where, at,
                       True):  # fmt: skip
        release(pb, free, m)
        return 0
    count = 0
    while True:
        if out_of_time(clock, m / 8.0 + 1.0):
            release(pb, free, m)
            return count
        best_r, best_idx = -1.0, -1
        for idx in range(m):
            if where[idx] >= 0:
                r = ratio[idx]
                if noise > 0.0:  # drawn afresh at every pick
                    r *= 1.0 - noise * np.random.random()
                if r > best_r or (r == best_r and free[idx] < free[best_idx]):
                    best_r, best_idx = r, idx
        if best_idx < 0:
            break
        u, k, p = free[best_idx], where[best_idx], at[best_idx]
        a, b = tours[k, p - 1], tours[k, p]
        _insert_node(st, pb, k, p, u)
        count += 1
        where[best_idx] = -2  # inserted
        n_todo = 0
        for idx in range(m):
            if where[idx] == k:
                # as in insert_all: a best place in tour k stays while it fits and its arc
                # was not the one split (by latency every later arrival moved)
                q = at[idx]
                if lat > 0.0 or q == p or times[k] + added[idx] > budgets[k]:
                    queued[idx] = True
                    todo[n_todo] = idx
                    n_todo += 1
                elif q > p:
                    at[idx] = q + 1
        for q in (p, p + 1):
            e, f = tours[k, q - 1], tours[k, q]
            if tour_of[e] != -2 and tour_of[f] != -2:
                continue
            # a new first or last place: the nodes that fit there (:func:`candidates`),
            # added or re-priced
            g = pb[8][k]
            room = budgets[k] - times[k] + pb[0][g, e, f]
            tick(clock, n / 32.0)
            for x in range(n):
                if tour_of[x] != -1 or score[x] <= 0.0:
                    continue
                if not _fits_end(pb, g, e, f, room, x):
                    continue
                idx = slot[x]
                if idx < 0:
                    idx = m
                    slot[x] = m
                    free[m] = x
                    m += 1
                if where[idx] != -2 and not queued[idx]:
                    queued[idx] = True
                    todo[n_todo] = idx
                    n_todo += 1
        for c in (a, u, b):
            if tour_of[c] == -2:
                continue  # the source or a start node: left out (:func:`candidates`)
            tick(clock, (rptr[c + 1] - rptr[c]) / 4.0)
            hub = hubs[c]
            for e in range(rptr[c], rptr[c + 1]):
                x = ridx[e]
                if tour_of[x] != -1 or score[x] <= 0.0:
                    continue
                if hub >= 0 and not _next_to_hub(st, pb, k, st[5][c], hub, x):
                    continue  # no new place next to the hub fits x: its best is unchanged
                idx = slot[x]
                if idx < 0:
                    idx = m
                    slot[x] = m
                    free[m] = x
                    m += 1
                if not queued[idx]:
                    queued[idx] = True
                    todo[n_todo] = idx
                    n_todo += 1
        price_nodes(st, pb, free, todo, n_todo, alpha, ratio_eps, lat, ratio, added, where, at,
                    False)  # fmt: skip
        for t in range(n_todo):
            queued[todo[t]] = False
    release(pb, free, m)
    changed[INS, :] = 0
    freed[INS, :] = 0
    return count


@njit(cache=True, nogil=True)
def insert_all(st, pb, noise, ratio_eps, alpha=1.0, lat=0.0):
    """Insert unvisited nodes greedily by ``score ** alpha`` per added cost until none fits.

    The cost is the added flight time, or with ``lat > 0`` the added score-weighted
    arrival times (:func:`best_insertion`). ``noise`` in [0, 1) scales each ratio by a
    random factor in ``[1 - noise, 1]``, drawn afresh for every node at every pick.
    Returns the number of nodes inserted.

    Each unvisited node's best insertion is cached: inserting ``u`` into tour ``k``
    between ``a`` and ``b`` changes only tour ``k`` (its positions, its time, its arrival
    times), so only the nodes with ``a``, ``u`` or ``b`` among their neighbours (the only
    new places) and the nodes whose best place in ``k`` no longer fits or was the arc
    split (by latency: every node whose best place was in ``k``) are re-evaluated: the
    same greedy sequence as re-evaluating every node after every insertion, at a fraction
    of the cost (the recreate step was ~90 % of an iteration on 600 nodes). With granular
    candidate sets on (``pb[11]`` not empty), :func:`_insert_granular`.

    (The nodes are priced in batches by :func:`price_nodes`: all of them first, then
    after each pick the ones to re-price.)
    """
    if pb[11].shape[0] > 0:
        return _insert_granular(st, pb, noise, ratio_eps, alpha, lat)
    tour_of = st[4]
    nb, score = pb[2], pb[3]
    n = len(tour_of)
    free = np.flatnonzero((tour_of == -1) & (score > 0.0))
    m = len(free)
    ratio = np.full(m, -1.0)
    added = np.zeros(m)
    where = np.full(m, -1, dtype=np.int64)
    at = np.full(m, -1, dtype=np.int64)
    tours, times = st[0], st[2]
    budgets = pb[1]
    clock = pb[10]
    todo = np.arange(m)
    if not price_nodes(st, pb, free, todo, m, alpha, ratio_eps, lat, ratio, added, where, at, True):
        return 0
    count = 0
    # the nodes listing each node (a reverse map of the m lists, built at the first pick
    # that inserts: most calls of the local search insert nothing): an insertion between
    # a and b re-prices the nodes that list a, u or b from their reverse lists, where a
    # scan of every list per pick was ~60 % of the recreate step on 600 nodes
    lptr = np.zeros(0, dtype=np.int64)
    lidx = np.zeros(0, dtype=np.int64)
    redo = np.zeros(m, dtype=np.bool_)
    while True:
        # a pick scans the m nodes, and the re-prices after it their reverse lists
        if out_of_time(clock, m / 8.0 + 1.0):
            return count
        best_r, best_idx = -1.0, -1
        for idx in range(m):
            if where[idx] >= 0:
                r = ratio[idx]
                if noise > 0.0:  # drawn afresh at every pick
                    r *= 1.0 - noise * np.random.random()
                if r > best_r:
                    best_r, best_idx = r, idx
        if best_idx < 0:
            return count
        u, k, p = free[best_idx], where[best_idx], at[best_idx]
        a, b = tours[k, p - 1], tours[k, p]
        _insert_node(st, pb, k, p, u)
        count += 1
        where[best_idx] = -2  # inserted
        if len(lptr) == 0:
            lptr, lidx = _list_map(nb, free, m, n)
            tick(clock, m * nb.shape[1] / 8.0)
        for c in (a, u, b):
            for e in range(lptr[c], lptr[c + 1]):
                redo[lidx[e]] = True
        n_todo = 0
        for idx in range(m):
            if where[idx] == -2:
                continue
            again = redo[idx]
            redo[idx] = False
            if not again and where[idx] == k:
                # by added time, a best place in tour k stays the best while it fits and
                # its arc was not the one split (the places elsewhere did not change, the
                # new ones are next to a, u or b); by latency every later arrival moved
                q = at[idx]
                if lat > 0.0 or q == p or times[k] + added[idx] > budgets[k]:
                    again = True
                elif q > p:
                    at[idx] = q + 1
            if again:
                todo[n_todo] = idx
                n_todo += 1
        price_nodes(st, pb, free, todo, n_todo, alpha, ratio_eps, lat, ratio, added, where, at,
                    False)  # fmt: skip
        redo[best_idx] = False


@njit(cache=True, nogil=True)
def _list_map(nb, free, m, n):
    """Where each node appears in the lists of ``free[:m]``, in CSR form: ``lidx[lptr[v]:
    lptr[v + 1]]`` are the indices ``idx`` (into ``free``) whose node lists ``v`` (a repeated
    entry once per repeat)."""
    lptr = np.zeros(n + 1, dtype=np.int64)
    for idx in range(m):
        for w in nb[free[idx]]:
            lptr[w + 1] += 1
    for v in range(n):
        lptr[v + 1] += lptr[v]
    fill = lptr[:-1].copy()
    lidx = np.empty(lptr[n], dtype=np.int64)
    for idx in range(m):
        for w in nb[free[idx]]:
            lidx[fill[w]] = idx
            fill[w] += 1
    return lptr, lidx


@njit(cache=True, nogil=True)
def replace_pass(st, pb):
    """Swap an unvisited node for a visited one when it scores more, or as much but shorter.

    One sweep over the unvisited nodes that count, in index order (a node the sweep frees
    after its current one is swept too); with granular candidate sets on (``pb[11]`` not
    empty) over those of :func:`candidates` only (the tours changed and the nodes freed
    since the last sweep). Each node takes the first replacement that applies among the
    visits next to its neighbours (written out here: a call per node with the state's
    arrays took most of the pass, 0.11 ms against 0.03 ms a sweep on 600 nodes).
    """
    tours, lens, times, tour_of, pos = st[0], st[1], st[2], st[4], st[5]
    cost, budgets, nb, score, cls = pb[0], pb[1], pb[2], pb[3], pb[8]
    count = 0
    if pb[11].shape[0] > 0:
        changed, freed = pb[13], pb[14]
        free, m = candidates(st, pb, REP, changed[REP].copy(), False)
        release(pb, free, m)
        changed[REP, :] = 0
        freed[REP, :] = 0
    else:
        free = np.flatnonzero((tour_of == -1) & (score > 0.0))
        m = len(free)
    # in index order: the nodes to sweep and those the sweep frees after its current one
    # (``later``: few)
    later = np.empty(16, dtype=np.int64)
    n_later = 0
    idx = 0
    while True:
        u, pick = -1, -1
        if idx < m:
            u = free[idx]
        for e in range(n_later):
            if later[e] >= 0 and (u < 0 or later[e] < u):
                u, pick = later[e], e
        if u < 0:
            return count
        if pick >= 0:
            later[pick] = -1
        else:
            idx += 1
        if tour_of[u] != -1:
            continue
        if out_of_time(pb[10], 1.0):
            return count
        w = -1
        for w0 in nb[u]:
            k = tour_of[w0]
            if k < 0:
                continue
            p0 = pos[w0]
            for p in (p0 - 1, p0, p0 + 1):
                if p < 1 or p > lens[k] - 2:
                    continue
                x = tours[k, p]
                if score[u] < score[x]:
                    continue
                a, b, g = tours[k, p - 1], tours[k, p + 1], cls[k]
                d = cost[g, a, u] + cost[g, u, b] - cost[g, a, x] - cost[g, x, b]
                if times[k] + d > budgets[k]:
                    continue
                if score[u] > score[x] or d < -EPS:
                    tours[k, p] = u
                    tour_of[x] = -1
                    pb[14][:, x] = 1  # freed
                    refresh(st, pb, k)
                    mark_around(st, pb, k, p)
                    w = x
                    break
            if w >= 0:
                break
        if w >= 0:
            count += 1
            if w > u and score[w] > 0.0:
                if n_later == len(later):
                    later = np.concatenate((later, np.full(len(later), -1, dtype=np.int64)))
                later[n_later] = w
                n_later += 1


@njit(cache=True, nogil=True)
def _exchange_in_tour(st, pb, k, free, d, at, n_in, n_out):
    """The best 2-for-1 exchange in tour ``k``: (gain, time change, i, j, q, pi, pj).

    ``free`` are the unvisited nodes, ``d[idx]`` / ``at[idx]`` the cheapest detour of
    ``free[idx]`` into tour ``k`` next to a neighbour and its position (``inf``: none).
    The ``n_in`` unvisited nodes of most score per second of detour are paired, and each
    pair tried against the ``n_out`` visited nodes of least score per second saved: drop
    the visited node at position ``q``, insert ``free[i]`` before position ``pi`` and
    ``free[j]`` before ``pj`` of the tour without it (a node whose place was next to the
    dropped one goes between its two neighbours; both at one place in the better order,
    ``free[i]`` first). The best by score gained, then by time, among those within the
    budget; ``i < 0`` if none.
    """
    tours, lens, times = st[0], st[1], st[2]
    cost, budgets, score = pb[0], pb[1], pb[3]
    g = pb[8][k]
    best = (0.0, 0.0, -1, -1, -1, -1, -1)
    if lens[k] < 3:
        return best
    ratio = np.empty(len(free))
    for idx in range(len(free)):
        ratio[idx] = -1.0 if d[idx] == np.inf else score[free[idx]] / (max(d[idx], 0.0) + 1e-9)
    cand = np.argsort(-ratio)[:n_in]
    cand = cand[ratio[cand] >= 0.0]
    if len(cand) < 2:
        return best
    inner = lens[k] - 2
    saved = np.empty(inner)
    worst = np.empty(inner)
    for q in range(1, lens[k] - 1):
        a, v, b = tours[k, q - 1], tours[k, q], tours[k, q + 1]
        saved[q - 1] = cost[g, a, v] + cost[g, v, b] - cost[g, a, b]
        worst[q - 1] = score[v] / (max(saved[q - 1], 0.0) + 1e-9)
    outs = np.argsort(worst)[:n_out] + 1
    tol = 1e-9 * max(1.0, score.max())
    slack = budgets[k] - times[k]
    n_c = len(cand)
    place = np.empty(n_c, dtype=np.int64)  # position in the tour without the dropped node
    price = np.empty(n_c)
    end_a = np.empty(n_c, dtype=np.int64)  # the arc (end_a, end_b) it goes into
    end_b = np.empty(n_c, dtype=np.int64)
    for q in outs:
        # dropping position q rewrites arcs q and q + 1 into one: (a, b)
        a, b = tours[k, q - 1], tours[k, q + 1]
        drop = score[tours[k, q]]
        for x in range(n_c):
            i = cand[x]
            u = free[i]
            if at[i] == q or at[i] == q + 1:
                place[x], end_a[x], end_b[x] = q, a, b
                price[x] = cost[g, a, u] + cost[g, u, b] - cost[g, a, b]
            else:
                place[x] = at[i] - 1 if at[i] > q else at[i]
                end_a[x], end_b[x] = tours[k, at[i] - 1], tours[k, at[i]]
                price[x] = d[i]
        for x in range(n_c):
            for y in range(x + 1, n_c):
                u, w = free[cand[x]], free[cand[y]]
                gain = score[u] + score[w] - drop
                if gain <= tol or gain < best[0] - tol:
                    continue
                first, second = x, y
                if place[x] != place[y]:
                    add = price[x] + price[y]
                else:  # both into one arc (e, f): e-u-w-f or e-w-u-f
                    e, f = end_a[x], end_b[x]
                    uw = cost[g, e, u] + cost[g, u, w] + cost[g, w, f]
                    wu = cost[g, e, w] + cost[g, w, u] + cost[g, u, f]
                    if wu < uw:
                        first, second = y, x
                    add = min(uw, wu) - cost[g, e, f]
                delta = add - saved[q - 1]
                if delta > slack:
                    continue
                if gain > best[0] + tol or delta < best[1]:
                    best = (gain, delta, cand[first], cand[second], q, place[first], place[second])
    return best


@njit(cache=True, nogil=True)
def exchange_pass(st, pb, n_in, n_out):
    """2-for-1 exchange: a tour drops one visited node and takes two unvisited ones.

    Stronger than :func:`replace_pass` where every budget is full (tight budgets): the
    two insertions together may cost more than the tour's slack, which the dropped
    node's saving pays for, so no single insertion or replacement finds them. Each
    tour applies its best exchange (:func:`_exchange_in_tour`) that gains score within
    its budget. Returns the number of exchanges applied.
    """
    tours, lens, times, tour_of, pos = st[0], st[1], st[2], st[4], st[5]
    cost, budgets, nb, score, starts, s, cls = pb[0], pb[1], pb[2], pb[3], pb[4], pb[5], pb[8]
    n_tours = len(lens)
    if pb[11].shape[0] > 0:
        # granular: the tours changed since the last pass, and those next to a node freed
        # since; the unvisited nodes next to them (:func:`candidates`)
        changed, freed = pb[13], pb[14]
        on = changed[EXC].copy()
        for v in range(len(tour_of)):
            if freed[EXC, v] and tour_of[v] == -1:
                for w in nb[v]:
                    if tour_of[w] >= 0:
                        on[tour_of[w]] = 1
                    elif tour_of[w] == -2:
                        on[:] = 1
        found, m = candidates(st, pb, EXC, on, False)
        release(pb, found, m)
        free = found[:m]
        changed[EXC, :] = 0
        freed[EXC, :] = 0
    else:
        on = np.ones(n_tours, dtype=np.uint8)
        free = np.flatnonzero((tour_of == -1) & (score > 0.0))
        m = len(free)
    if m < 2:
        return 0
    # each unvisited node's cheapest detour into each tour, next to a neighbour
    d = np.full((n_tours, m), np.inf)
    at = np.zeros((n_tours, m), dtype=np.int64)
    for idx in range(m):
        if out_of_time(pb[10], 1.0):
            return 0
        u = free[idx]
        prev = -1
        for w in nb[u]:
            if w == prev:
                continue  # a repeated bridge: the same places
            prev = w
            k = tour_of[w]
            if k >= 0:
                g = cls[k]
                for p in (pos[w], pos[w] + 1):
                    a, b = tours[k, p - 1], tours[k, p]
                    c = cost[g, a, u] + cost[g, u, b] - cost[g, a, b]
                    if c < d[k, idx]:
                        d[k, idx], at[k, idx] = c, p
            elif k == -2:
                for q in range(n_tours):
                    if lens[q] < 3:
                        continue
                    g = cls[q]
                    p = lens[q] - 1 if w == s else (1 if w == starts[q] else -1)
                    if p < 0:
                        continue
                    a, b = tours[q, p - 1], tours[q, p]
                    c = cost[g, a, u] + cost[g, u, b] - cost[g, a, b]
                    if c < d[q, idx]:
                        d[q, idx], at[q, idx] = c, p
    count = 0
    for k in range(n_tours):
        if not on[k]:
            continue
        tick(pb[10], n_in * n_in * n_out / 4.0)
        _, _, i, j, q, pi, pj = _exchange_in_tour(st, pb, k, free, d[k], at[k], n_in, n_out)
        if i < 0:
            continue
        u, w = free[i], free[j]
        length = lens[k]
        saved_row = tours[k, :length].copy()
        _remove_span(st, pb, k, q, q)
        # the later place first (the earlier one keeps its position); at one place, u
        # goes first
        if pi > pj:
            _insert_node(st, pb, k, pi, u)
            _insert_node(st, pb, k, pj, w)
        else:
            _insert_node(st, pb, k, pj, w)
            _insert_node(st, pb, k, pi, u)
        if times[k] > budgets[k]:
            # (only by rounding: the move was priced within the budget) undo it
            tour_of[u] = -1
            tour_of[w] = -1
            pb[14][:, u] = 1
            pb[14][:, w] = 1
            tours[k, :length] = saved_row
            lens[k] = length
            refresh(st, pb, k)
            continue
        d[:, i] = np.inf
        d[:, j] = np.inf
        count += 1
    return count


# -- moves that shorten tours -------------------------------------------------------------
@njit(cache=True, nogil=True)
def _reverse(st, pb, k, lo, hi):
    tours = st[0]
    mark = pb[7]
    mark[tours[k, lo - 1]] = 1
    mark[tours[k, lo]] = 1
    mark[tours[k, hi]] = 1
    mark[tours[k, hi + 1]] = 1
    while lo < hi:
        tours[k, lo], tours[k, hi] = tours[k, hi], tours[k, lo]
        lo += 1
        hi -= 1
    refresh(st, pb, k)


@njit(cache=True, nogil=True)
def two_opt(st, pb, k):
    """2-opt on tour ``k``: new arcs (a, c) with ``c`` a neighbour of ``a``."""
    tours, lens, cum, tour_of, pos, rcum = st[0], st[1], st[3], st[4], st[5], st[6]
    cost, nb, starts, s = pb[0], pb[2], pb[4], pb[5]
    g = pb[8][k]
    count = 0
    i = 0
    dirty = pb[6]
    while i < lens[k] - 2:
        a, b = tours[k, i], tours[k, i + 1]
        if not (dirty[a] or dirty[b]):
            i += 1
            continue
        if out_of_time(pb[10], 1.0):
            return count
        for c in nb[a]:
            # c's position in tour k (the first one for the source-start), written out: a
            # call per neighbour with the arrays cost more than the lookup
            if tour_of[c] == k:
                j = pos[c]
            elif c == starts[k]:
                j = 0
            elif c == s:
                j = lens[k] - 1
            else:
                continue
            if i + 1 < j <= lens[k] - 2:
                d = tours[k, j + 1]
                delta = cost[g, a, c] + cost[g, b, d] - cost[g, a, b] - cost[g, c, d]
                # the reversed segment b..c flown backwards (asymmetric legs)
                delta += (rcum[k, j] - rcum[k, i + 1]) - (cum[k, j] - cum[k, i + 1])
                if delta < -EPS:
                    _reverse(st, pb, k, i + 1, j)
                    count += 1
                    break
            elif j + 1 < i:
                e = tours[k, j + 1]
                delta = cost[g, c, a] + cost[g, e, b] - cost[g, c, e] - cost[g, a, b]
                delta += (rcum[k, i] - rcum[k, j + 1]) - (cum[k, i] - cum[k, j + 1])
                if delta < -EPS:
                    _reverse(st, pb, k, j + 1, i)
                    count += 1
                    break
        i += 1
    return count


@njit(cache=True, nogil=True)
def _move_segment(st, pb, a, i, m, b, j, rev, buf):
    """Move positions ``i..i+m-1`` of tour ``a`` before position ``j`` of tour ``b``."""
    tours, lens = st[0], st[1]
    mark = pb[7]
    for node in (tours[a, i - 1], tours[a, i], tours[a, i + m - 1], tours[a, i + m]):
        mark[node] = 1
    mark[tours[b, j - 1]] = 1
    mark[tours[b, j]] = 1
    seg = tours[a, i : i + m].copy()
    if rev:
        seg = seg[::-1]
    if a == b:
        out = 0
        for p in range(lens[a]):
            if p == j:
                buf[out : out + m] = seg
                out += m
            if i <= p < i + m:
                continue
            buf[out] = tours[a, p]
            out += 1
        tours[a, :out] = buf[:out]
        refresh(st, pb, a)
        return
    length_b = lens[b]
    buf[:j] = tours[b, :j]
    buf[j : j + m] = seg
    buf[j + m : length_b + m] = tours[b, j:length_b]
    tours[b, : length_b + m] = buf[: length_b + m]
    lens[b] = length_b + m
    for p in range(i, lens[a] - m):
        tours[a, p] = tours[a, p + m]
    lens[a] -= m
    refresh(st, pb, a)
    refresh(st, pb, b)


@njit(cache=True, nogil=True)
def _segment_cost(tours, cost, a, i, m, g, backwards):
    """Time of segment positions ``i..i+m-1`` of tour ``a`` in class ``g``'s arc costs."""
    t = 0.0
    for p in range(i, i + m - 1):
        u, w = tours[a, p], tours[a, p + 1]
        t += cost[g, w, u] if backwards else cost[g, u, w]
    return t


@njit(cache=True, nogil=True)
def relocate(st, pb, buf):
    """Or-opt within and between tours: move a segment of 1-3 nodes next to a neighbour.

    Segments of 2-3 nodes look at fewer neighbours (:data:`SEGMENT_NEIGHBOURS`).
    """
    tours, lens, times, cum, tour_of, pos, rcum = st[0], st[1], st[2], st[3], st[4], st[5], st[6]
    cost, budgets, nb, starts, s, cls = pb[0], pb[1], pb[2], pb[4], pb[5], pb[8]
    n_tours = len(lens)
    dirty = pb[6]
    count = 0
    for v in range(len(tour_of)):
        if not dirty[v]:
            continue
        if out_of_time(pb[10], 2.0):
            return count
        for m in range(1, 4):
            a = tour_of[v]
            if a < 0:
                break
            i = pos[v]
            if i + m - 1 > lens[a] - 2:
                break
            e = tours[a, i + m - 1]
            p, q, g = tours[a, i - 1], tours[a, i + m], cls[a]
            inner = (cum[a, i + m - 1] - cum[a, i], rcum[a, i + m - 1] - rcum[a, i])
            gain = cost[g, p, v] + cost[g, e, q] - cost[g, p, q] + inner[0]
            best = (-EPS, -1.0, -1.0, 0.0)
            for c in range(nb.shape[1]):
                if m > 1 and SEGMENT_NEIGHBOURS <= c < LIST_NEIGHBOURS:
                    continue  # granular: a longer segment goes next to a near neighbour
                w = nb[v, c]
                if c > 0 and w == nb[v, c - 1]:
                    continue  # a repeated bridge: the same targets
                on = tour_of[w]
                if on == -1:
                    continue
                # the targets: before and after w in its tour, or where w is the source
                # or a start node, every tour's last or first place. The segment goes in
                # forwards or backwards, priced in tour b's costs; ``gain`` is what tour a
                # saves, the segment's own arcs included. (Written out: a call per target
                # with its arrays took ten times the arithmetic, 2.5 ms against 0.25 ms
                # for the ~37,000 targets of a 600-node field; the same moves.)
                for b in range(n_tours):
                    if on >= 0 and b != on:
                        continue
                    h = cls[b]
                    inner_f, inner_b = inner
                    if h != g:
                        inner_f = _segment_cost(tours, cost, a, i, m, h, False)
                        inner_b = _segment_cost(tours, cost, a, i, m, h, True)
                    for side in range(2):
                        if on >= 0:
                            j = pos[w] + side
                        elif side == 0:
                            if w != s:
                                continue
                            j = lens[b] - 1
                        else:
                            if w != starts[b]:
                                continue
                            j = 1
                        if j < 1 or j > lens[b] - 1 or (a == b and i <= j <= i + m):
                            continue
                        x, y = tours[b, j - 1], tours[b, j]
                        fwd = cost[h, x, v] + cost[h, e, y] - cost[h, x, y] + inner_f
                        bwd = cost[h, x, e] + cost[h, v, y] - cost[h, x, y] + inner_b
                        ins = min(fwd, bwd)
                        delta = ins - gain
                        if delta >= best[0]:
                            continue
                        new_b = times[b] + delta if a == b else times[b] + ins
                        if new_b > budgets[b]:
                            continue
                        best = (delta, float(b), float(j), 1.0 if bwd < fwd else 0.0)
            if best[1] >= 0:
                _move_segment(st, pb, a, i, m, int(best[1]), int(best[2]), best[3] > 0.5, buf)
                count += 1
                break
    return count


@njit(cache=True, nogil=True)
def swap(st, pb):
    """Exchange two nodes of different tours so that one lands next to its neighbour."""
    tours, lens, times, tour_of, pos = st[0], st[1], st[2], st[4], st[5]
    cost, budgets, nb, cls = pb[0], pb[1], pb[2], pb[8]
    dirty = pb[6]
    count = 0
    for v in range(len(tour_of)):
        a = tour_of[v]
        if a < 0 or not dirty[v]:
            continue
        if out_of_time(pb[10], 1.0):
            return count
        done = False
        for w0 in nb[v]:
            i = pos[v]
            b = tour_of[w0]
            if b < 0 or b == a:
                continue
            j0 = pos[w0]
            for j in (j0 - 1, j0, j0 + 1):
                if j < 1 or j > lens[b] - 2:
                    continue
                w = tours[b, j]
                pv, nv = tours[a, i - 1], tours[a, i + 1]
                pw, nw = tours[b, j - 1], tours[b, j + 1]
                ga, gb = cls[a], cls[b]
                da = cost[ga, pv, w] + cost[ga, w, nv] - cost[ga, pv, v] - cost[ga, v, nv]
                db = cost[gb, pw, v] + cost[gb, v, nw] - cost[gb, pw, w] - cost[gb, w, nw]
                if da + db < -EPS and times[a] + da <= budgets[a] and times[b] + db <= budgets[b]:
                    tours[a, i], tours[b, j] = w, v
                    refresh(st, pb, a)
                    refresh(st, pb, b)
                    mark_around(st, pb, a, i)
                    mark_around(st, pb, b, j)
                    count += 1
                    done = True
                    break
            if done:
                break
    return count


@njit(cache=True, nogil=True)
def _exchange_tails(st, pb, a, i, b, j, buf):
    """Tour a becomes a[:i+1] + b[j:], tour b becomes b[:j] + a[i+1:]."""
    tours, lens = st[0], st[1]
    la, lb = lens[a], lens[b]
    tail_a = tours[a, i + 1 : la].copy()
    nb_tail = lb - j
    buf[:nb_tail] = tours[b, j:lb]
    tours[b, j : j + len(tail_a)] = tail_a
    lens[b] = j + len(tail_a)
    tours[a, i + 1 : i + 1 + nb_tail] = buf[:nb_tail]
    lens[a] = i + 1 + nb_tail
    refresh(st, pb, a)
    refresh(st, pb, b)
    mark_around(st, pb, a, i)
    mark_around(st, pb, b, j)


@njit(cache=True, nogil=True)
def two_opt_star(st, pb, buf):
    """Exchange the tails of two tours (both end at the source), joining neighbours."""
    tours, lens, times, cum, tour_of, pos, xcum = st[0], st[1], st[2], st[3], st[4], st[5], st[8]
    cost, budgets, nb, s, cls = pb[0], pb[1], pb[2], pb[5], pb[8]
    n_tours = len(lens)
    count = 0
    for a in range(n_tours):
        i = 0
        while i < lens[a] - 1:
            v, nxt = tours[a, i], tours[a, i + 1]
            done = False
            if not (pb[6][v] or pb[6][nxt]):
                i += 1
                continue
            if out_of_time(pb[10], 1.0):
                return count
            prev = -1
            for w in nb[v]:
                if w == prev:
                    continue  # a repeated bridge: the same exchanges
                prev = w
                for b in range(n_tours):
                    if b == a:
                        continue
                    if tour_of[w] == b:
                        j = pos[w]
                    elif w == s:
                        j = lens[b] - 1
                    else:
                        continue
                    pw = tours[b, j - 1]
                    ga, gb = cls[a], cls[b]
                    if ga == gb:
                        tail_b, tail_a = times[b] - cum[b, j], times[a] - cum[a, i + 1]
                    else:  # each tail priced in its new owner's costs
                        tail_b = xcum[ga, b, lens[b] - 1] - xcum[ga, b, j]
                        tail_a = xcum[gb, a, lens[a] - 1] - xcum[gb, a, i + 1]
                    new_a = cum[a, i] + cost[ga, v, w] + tail_b
                    new_b = cum[b, j - 1] + cost[gb, pw, nxt] + tail_a
                    if (
                        new_a + new_b < times[a] + times[b] - EPS
                        and new_a <= budgets[a]
                        and new_b <= budgets[b]
                    ):
                        _exchange_tails(st, pb, a, i, b, j, buf)
                        count += 1
                        done = True
                        break
                if done:
                    break
            i += 1
    return count


@njit(cache=True, nogil=True)
def local_search(st, pb, buf, ratio_eps, max_rounds, filled=False, exchange=False):
    """Insert, replace and shorten until no move improves (or ``max_rounds`` rounds).

    With ``exchange``, a round in which no move applied ends with the 2-for-1 exchange
    (:func:`exchange_pass`); if it applies, the rounds go on.

    The first round examines the nodes marked so far (see :func:`mark_all` to examine all).
    With ``filled`` (the caller has just run :func:`insert_all`: no unvisited node fits
    anywhere) the first round skips its insertion pass, which would insert nothing.
    Returns the number of moves of the last round (0: no move applies any more; at least
    1 when the deadline, ``pb[10]``, cut it short).
    """
    n_tours = len(st[1])
    dirty, mark, clock = pb[6], pb[7], pb[10]
    count = 0
    for r in range(max_rounds):
        if out_of_time(clock, 0.0):
            return max(count, 1)
        dirty[:] = mark
        mark[:] = 0
        count = 0 if filled and r == 0 else insert_all(st, pb, 0.0, ratio_eps)
        count += replace_pass(st, pb)
        for k in range(n_tours):
            count += two_opt(st, pb, k)
        count += relocate(st, pb, buf)
        count += swap(st, pb)
        count += two_opt_star(st, pb, buf)
        if clock[STOPPED] != 0.0:
            # cut short: the nodes not examined stay marked for a later call
            for v in range(len(mark)):
                if dirty[v]:
                    mark[v] = 1
            return max(count, 1)
        if count == 0 and exchange:
            count = exchange_pass(st, pb, EXCHANGE_IN, EXCHANGE_OUT)
            if clock[STOPPED] != 0.0:
                return max(count, 1)
        if count == 0:
            return 0
    return count


@njit(cache=True, nogil=True)
def mark_all(pb):
    """Have the next local-search round examine every node (every tour changed)."""
    pb[7][:] = 1
    pb[13][...] = 1


@njit(cache=True, nogil=True)
def clear_changes(pb):
    """The current state is the reference of the granular candidate sets: no tour changed
    and no node freed since (a local optimum: no unvisited node fits anywhere)."""
    pb[13][...] = 0
    pb[14][...] = 0


# -- the tour-then-drop seed (one UAV) ----------------------------------------------------------
@njit(cache=True, nogil=True)
def _root(parent, v):
    while parent[v] != v:
        parent[v] = parent[parent[v]]
        v = parent[v]
    return v


@njit(cache=True, nogil=True)
def greedy_edge_tour(cost, nb, start, source, take, clock):
    """Greedy-edge tour from ``start`` through every node with ``take`` set, to ``source``.

    The neighbour-list arcs, shortest first (by the round trip ``c(i, j) + c(j, i)``),
    join nodes of degree < 2 in different fragments; the fragments are then chained
    from ``start``'s, each time to the nearest free fragment end (O(fragments^2)), and
    ``source`` goes last. A better start for 2-opt and or-opt than a nearest-neighbour
    tour (Johnson & McGeoch's experiments: ~15-20 % above the optimum before the local
    search, ~25 % for the nearest neighbour). After 2-opt and or-opt on TSPLIB fl1400 /
    pcb3038: 20,802 / 142,830 from it, 22,017 / 145,920 from the nearest neighbour.
    Past the ``clock``'s deadline it returns an empty array.
    """
    n = len(take)
    inside = take.copy()
    inside[start] = True
    inside[source] = True
    k = nb.shape[1]
    ei = np.empty(n * k, dtype=np.int64)
    ej = np.empty(n * k, dtype=np.int64)
    ew = np.empty(n * k)
    m = 0
    for i in range(n):
        if not inside[i]:
            continue
        for w in nb[i]:
            if w > i and inside[w]:
                ei[m], ej[m], ew[m] = i, w, cost[i, w] + cost[w, i]
                m += 1
    order = np.argsort(ew[:m], kind="mergesort")
    parent = np.arange(n)
    adj = np.full((n, 2), -1, dtype=np.int64)
    deg = np.zeros(n, dtype=np.int64)
    for e in order:
        i, j = ei[e], ej[e]
        if deg[i] >= 2 or deg[j] >= 2:
            continue
        ri, rj = _root(parent, i), _root(parent, j)
        if ri == rj:
            continue
        parent[ri] = rj
        adj[i, deg[i]] = j
        adj[j, deg[j]] = i
        deg[i] += 1
        deg[j] += 1
    count = 1 if start == source else 0  # the nodes before the final source
    for v in range(n):
        if inside[v] and v != source:
            count += 1
    out = np.empty(count + 1, dtype=np.int64)
    used = np.zeros(n, dtype=np.bool_)
    used[source] = True  # it goes last; its fragment is cut there
    p = 0
    at = start
    while True:
        # walk the fragment from ``at`` (an end of it, or ``start``) to its other end
        prev = -1
        while True:
            used[at] = True
            out[p] = at
            p += 1
            nxt = -1
            for q in range(deg[at]):
                w = adj[at, q]
                if w != prev and not used[w]:
                    nxt = w
            if nxt < 0:
                break
            prev, at = at, nxt
        if p == count:
            break
        if out_of_time(clock, n / 16.0):
            return np.empty(0, dtype=np.int64)
        # the nearest free node of degree < 2 (a fragment end, or a node cut off by the
        # source's removal), else any free node
        best, nxt = np.inf, -1
        for w in range(n):
            if inside[w] and not used[w] and cost[at, w] < best:
                if deg[w] < 2 or _free_degree(adj, deg, used, w) < 2:
                    best, nxt = cost[at, w], w
        if nxt < 0:
            for w in range(n):
                if inside[w] and not used[w] and cost[at, w] < best:
                    best, nxt = cost[at, w], w
        at = nxt
    out[count] = source
    return out


@njit(cache=True, nogil=True)
def _free_degree(adj, deg, used, v):
    """How many of ``v``'s fragment neighbours are not yet used."""
    free = 0
    for q in range(deg[v]):
        if not used[adj[v, q]]:
            free += 1
    return free


@njit(cache=True, nogil=True)
def drop_to_budget(tour, cost, score, label, budget, clock):
    """Cut ``tour`` down to ``budget`` by removing what costs most time per score.

    Each step removes one interior node, or one run of consecutive nodes of the same
    cluster (``label``): the one of least score per second saved, the saving counted at
    most up to the excess over the budget (so that near the end a small cut is not
    outbid by a whole cluster it would not need). O(length) per step. Returns the cut
    tour (the first and last node stay), over the budget only if no removal saves time;
    past the ``clock``'s deadline, an empty array.
    """
    t = tour.copy()
    m = len(t)
    length = 0.0
    for p in range(m - 1):
        length += cost[t[p], t[p + 1]]
    while length > budget and m > 2:
        if out_of_time(clock, m / 4.0):
            return np.empty(0, dtype=t.dtype)
        excess = length - budget
        best_r, lo, hi = np.inf, -1, -1
        for p in range(1, m - 1):
            a, v, b = t[p - 1], t[p], t[p + 1]
            save = cost[a, v] + cost[v, b] - cost[a, b]
            r = score[v] / max(min(save, excess), 1e-12)
            if save > 0.0 and r < best_r:
                best_r, lo, hi = r, p, p
            if p > 1 and label[a] == label[v]:
                continue
            # the run of v's cluster that starts at p
            q, inner, total = p, 0.0, score[v]
            while q + 1 < m - 1 and label[t[q + 1]] == label[v]:
                inner += cost[t[q], t[q + 1]]
                total += score[t[q + 1]]
                q += 1
            if q > p:
                save = cost[a, v] + inner + cost[t[q], t[q + 1]] - cost[a, t[q + 1]]
                r = total / max(min(save, excess), 1e-12)
                if save > 0.0 and r < best_r:
                    best_r, lo, hi = r, p, q
        if lo < 0:
            break  # nothing left whose removal saves time (the caller checks the budget)
        width = hi - lo + 1
        for p in range(lo, m - width):
            t[p] = t[p + width]
        m -= width
        length = 0.0
        for p in range(m - 1):
            length += cost[t[p], t[p + 1]]
    return t[:m].copy()


@njit(cache=True, nogil=True)
def split_runs(inner, cost, cls, budgets, score, source, clock):
    """The runs of ``inner`` (a tour's order) of most score, one per UAV at most, in order.

    UAV ``k`` flies the ``k``-th run ``inner[lo[k]:hi[k]]`` from ``source`` and back
    within ``budgets[k]`` (its costs ``cost[cls[k]]``), the runs disjoint and in the
    order of ``inner`` (``lo[k] == hi[k]``: UAV ``k`` flies none); nodes between runs stay
    unvisited. Exact over these choices, by dynamic programming over (UAV, position):
    ``best[k, i]``, the most score the UAVs ``k..`` collect from positions ``i..``, is the
    best of UAV ``k`` flying nothing, starting after ``i``, or flying ``i..j`` for any
    ``j`` that fits; O(UAVs x positions x longest run). Returns ``(lo, hi)``; past the
    ``clock``'s deadline, two empty arrays.
    """
    m, n_k = len(inner), len(budgets)
    gain = np.zeros(m + 1)
    for i in range(m):
        gain[i + 1] = gain[i] + score[inner[i]]
    best = np.zeros((n_k + 1, m + 1))
    end = np.full((n_k, m + 1), -2, dtype=np.int64)  # -2: flies nothing, -1: starts later
    path = np.zeros(max(m, 1))
    for k in range(n_k - 1, -1, -1):
        c = cost[cls[k]]
        for i in range(1, m):
            path[i] = path[i - 1] + c[inner[i - 1], inner[i]]
        best[k, m] = best[k + 1, m]
        for i in range(m - 1, -1, -1):
            if out_of_time(clock, 1.0):
                return np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64)
            v, choice = best[k + 1, i], -2
            if best[k, i + 1] > v:
                v, choice = best[k, i + 1], -1
            out = c[source, inner[i]]
            for j in range(i, m):
                along = out + path[j] - path[i]
                if along > budgets[k]:
                    break  # the path alone is over: no longer run fits
                tick(clock, 1.0)
                if along + c[inner[j], source] <= budgets[k]:
                    w = gain[j + 1] - gain[i] + best[k + 1, j + 1]
                    if w > v:
                        v, choice = w, j + 1
            best[k, i] = v
            end[k, i] = choice
    lo = np.zeros(n_k, dtype=np.int64)
    hi = np.zeros(n_k, dtype=np.int64)
    k, i = 0, 0
    while k < n_k:
        choice = end[k, i] if i < m else -2
        if choice == -1:
            i += 1
            continue
        lo[k] = i
        hi[k] = i if choice == -2 else choice
        i = hi[k]
        k += 1
    return lo, hi


# -- ruin and recreate ------------------------------------------------------------------------
@njit(cache=True, nogil=True)
def _ruin_size(st, max_remove, frac, scale):
    """Random number of nodes to remove: 1 .. the cap, sized to the tours.

    The cap is ``max(max_remove, scale * longest tour)`` (a long tour is ruined in
    proportion to its length), at most ``max(8, frac * visited)`` and the visited count.
    """
    visited = 0
    for v in range(len(st[4])):
        if st[4][v] >= 0:
            visited += 1
    if visited == 0:
        return 0
    longest = st[1].max() - 2
    cap = min(max(max_remove, int(scale * longest)), max(8, int(frac * visited)), visited)
    return np.random.randint(1, cap + 1)


@njit(cache=True, nogil=True)
def ruin_strings(st, pb, target, max_string):
    """Remove strings of consecutive nodes from the tours near a random visited node."""
    lens, tour_of, pos = st[1], st[4], st[5]
    nb = pb[2]
    visited = np.flatnonzero(tour_of >= 0)
    if len(visited) == 0:
        return
    centre = visited[np.random.randint(0, len(visited))]
    removed = 0
    for idx in range(-1, nb.shape[1]):
        if removed >= target:
            return
        w = centre if idx < 0 else nb[centre, idx]
        k = tour_of[w]
        if k < 0:
            continue
        size = min(np.random.randint(1, max_string + 1), lens[k] - 2, target - removed)
        lo = max(1, pos[w] - np.random.randint(0, size))
        hi = min(lens[k] - 2, lo + size - 1)
        removed += hi - lo + 1
        _remove_span(st, pb, k, lo, hi)


@njit(cache=True, nogil=True)
def ruin_random(st, pb, target):
    """Remove ``target`` visited nodes chosen uniformly at random."""
    tour_of, pos = st[4], st[5]
    visited = np.flatnonzero(tour_of >= 0)
    np.random.shuffle(visited)
    for v in visited[: min(target, len(visited))]:
        k = tour_of[v]
        _remove_span(st, pb, k, pos[v], pos[v])


@njit(cache=True, nogil=True)
def ruin_worst(st, pb, target, noise):
    """Remove the ``target`` visited nodes of least score per second saved (noisy)."""
    tours, tour_of, pos = st[0], st[4], st[5]
    cost, score, cls = pb[0], pb[3], pb[8]
    visited = np.flatnonzero(tour_of >= 0)
    if len(visited) == 0:
        return
    ratio = np.empty(len(visited))
    for idx in range(len(visited)):
        v = visited[idx]
        k, p = tour_of[v], pos[v]
        a, b, g = tours[k, p - 1], tours[k, p + 1], cls[k]
        saved = cost[g, a, v] + cost[g, v, b] - cost[g, a, b]
        ratio[idx] = score[v] / (max(saved, 0.0) + 1e-9) * (1.0 - noise * np.random.random())
    order = np.argsort(ratio)
    for idx in order[: min(target, len(visited))]:
        v = visited[idx]
        _remove_span(st, pb, tour_of[v], pos[v], pos[v])


@njit(cache=True, nogil=True)
def ruin_tour(st, pb, max_remove):
    """Empty a random non-empty tour of at most ``max_remove`` nodes; False if none."""
    lens = st[1]
    busy = np.flatnonzero((lens > 2) & (lens - 2 <= max_remove))
    if len(busy) == 0:
        return False
    k = busy[np.random.randint(0, len(busy))]
    _remove_span(st, pb, k, 1, lens[k] - 2)
    return True


@njit(cache=True, nogil=True)
def cheapest_anywhere(st, pb, u):
    """Cheapest feasible insertion of ``u`` at any position of any tour: (cost, tour, pos).

    O(total tour length): the way into a cluster none of whose nodes is on a tour (every
    neighbour of its nodes may lie in the same cluster, so :func:`best_insertion` finds
    no place for them).
    """
    tours, lens, times = st[0], st[1], st[2]
    cost, budgets, cls = pb[0], pb[1], pb[8]
    bd, bk, bp = np.inf, -1, -1
    for k in range(len(lens)):
        g = cls[k]
        for p in range(1, lens[k]):
            a, b = tours[k, p - 1], tours[k, p]
            d = cost[g, a, u] + cost[g, u, b] - cost[g, a, b]
            if d < bd and times[k] + d <= budgets[k]:
                bd, bk, bp = d, k, p
    return bd, bk, bp


@njit(cache=True, nogil=True)
def seed_insert(st, pb, tries, ratio_eps, valued):
    """Open a region: insert a random unvisited node where it fits cheapest.

    Up to ``tries`` random picks, each placed at its cheapest detour from any tour
    position (:func:`cheapest_anywhere`). Without ``valued`` the first pick that fits is
    inserted; with it, the best of them by the unvisited score of its cluster (``pb[9]``;
    its own score when its cluster is already on a tour) per second of detour, with
    noise. Recreate then grows the tours around it: a way into clusters, and regions the
    greedy ratio avoids. Returns whether a node was inserted.
    """
    tour_of = st[4]
    score, label = pb[3], pb[9]
    free = np.flatnonzero((tour_of == -1) & (score > 0.0))
    if len(free) == 0:
        return False
    gain = np.zeros(label.max() + 1)
    touched = np.zeros(label.max() + 1, dtype=np.bool_)
    for v in range(len(tour_of)):
        if tour_of[v] >= 0:
            touched[label[v]] = True
        elif tour_of[v] == -1:
            gain[label[v]] += score[v]
    best_r, best_u, best_k, best_p = -1.0, -1, -1, -1
    for _ in range(tries):
        u = free[np.random.randint(0, len(free))]
        tick(pb[10], st[1].sum() / 16.0)
        d, k, p = cheapest_anywhere(st, pb, u)
        if k < 0:
            continue
        if not valued:
            best_u, best_k, best_p = u, k, p
            break
        value = score[u] if touched[label[u]] else gain[label[u]]
        r = value / (max(d, 0.0) + ratio_eps) * (1.0 - 0.5 * np.random.random())
        if r > best_r:
            best_r, best_u, best_k, best_p = r, u, k, p
    if best_u < 0:
        return False
    _insert_node(st, pb, best_k, best_p, best_u)
    return True


@njit(cache=True, nogil=True)
def ruin_cluster(st, pb, max_nodes):
    """Drop a whole cluster (``pb[9]``) of at most ``max_nodes`` visits from one tour.

    The tour is a random non-empty one: where tours share clusters, that one's work is
    what moves elsewhere (the other tours keep theirs). Half the time the cluster is a
    random one of the tour's, else its poorest (least visited score, noisy). Returns
    False if the tour has no such cluster.
    """
    lens, tour_of, pos = st[1], st[4], st[5]
    score, label = pb[3], pb[9]
    busy = np.flatnonzero(lens > 2)
    if len(busy) == 0:
        return False
    k = busy[np.random.randint(0, len(busy))]
    n_lab = label.max() + 1
    count = np.zeros(n_lab, dtype=np.int64)
    total = np.zeros(n_lab)
    for v in range(len(tour_of)):
        if tour_of[v] == k:
            count[label[v]] += 1
            total[label[v]] += score[v]
    fits = np.flatnonzero((count > 0) & (count <= max_nodes))
    if len(fits) == 0:
        return False
    if np.random.random() < 0.5:
        c = fits[np.random.randint(0, len(fits))]
    else:
        c, least = -1, np.inf
        for q in fits:
            key = total[q] * (1.0 - 0.5 * np.random.random())
            if key < least:
                c, least = q, key
    for v in range(len(tour_of)):
        if tour_of[v] == k and label[v] == c:
            _remove_span(st, pb, k, pos[v], pos[v])
    return True


@njit(cache=True, nogil=True)
def repair(st, pb):
    """Drop nodes from every tour over its budget until it fits: least score per second saved.

    The way back from an overfilled recreate (:func:`ils_batch`, ``params[21]``). Returns
    the number of nodes dropped.
    """
    tours, lens, times = st[0], st[1], st[2]
    cost, budgets, score, cls = pb[0], pb[1], pb[3], pb[8]
    count = 0
    for k in range(len(lens)):
        g = cls[k]
        while times[k] > budgets[k] and lens[k] > 2:
            tick(pb[10], lens[k] / 8.0)
            best_p, best_r = -1, np.inf
            for p in range(1, lens[k] - 1):
                a, v, b = tours[k, p - 1], tours[k, p], tours[k, p + 1]
                saved = cost[g, a, v] + cost[g, v, b] - cost[g, a, b]
                r = score[v] / (max(saved, 0.0) + 1e-9)
                if r < best_r:
                    best_p, best_r = p, r
            _remove_span(st, pb, k, best_p, best_p)
            count += 1
    return count


@njit(cache=True, nogil=True)
def ruin(st, pb, max_remove, max_string, frac, p_random, p_worst, p_tour, max_tour, scale):
    """Remove some visited nodes: strings near a node, random or worst nodes, or a tour."""
    target = _ruin_size(st, max_remove, frac, scale)
    if target == 0:
        return
    r = np.random.random()
    if r < p_tour and ruin_tour(st, pb, max_tour):
        return
    r = np.random.random()
    if r < p_random:
        ruin_random(st, pb, target)
    elif r < p_random + p_worst:
        ruin_worst(st, pb, target, 0.5)
    else:
        ruin_strings(st, pb, target, max_string)


@njit(cache=True, nogil=True)
def better(score_a, time_a, score_b, time_b):
    """Whether (score_a, time_a) beats (score_b, time_b): more score, then less time."""
    tol = 1e-9 * max(1.0, abs(score_b))
    if score_a > score_b + tol:
        return True
    return abs(score_a - score_b) <= tol and time_a < time_b - EPS


@njit(cache=True, nogil=True)
def ils_batch(cur, best, cand, pb, buf, n_iter, seed, temp0, weight, need, params, stats):
    """Run ``n_iter`` ruin-and-recreate iterations from ``cur``, recording ``best``.

    A candidate is ``cur`` ruined (:func:`ruin`), recreated with noisy greedy insertion
    (optionally after a random :func:`seed_insert`) and improved by :func:`local_search`.
    Solutions rank by score, then by the secondary key (:func:`secondary_of`: total time,
    or mean latency with ``params[15] = 1``). A candidate that beats ``best``
    (:func:`better`) becomes ``best`` and ``cur``; any other replaces ``cur`` under a
    simulated-annealing test on ``weight * score - secondary``; candidates scoring less
    than ``need`` are rejected (``need`` = the full score for the cover-all objectives and
    the latency phase). After ``params[8]`` iterations without a new best, ``cur``
    restarts from ``best``; with ``params[24] > 0`` (clustered fields, equal scores), more
    than one tour and no ``need``, with one of its tours emptied and rebuilt (a kick).

    The temperature follows the iteration count only, never the clock: it falls linearly
    from ``temp0`` to 0 over ``params[14]`` iterations, then reheats (``stats[1]`` counts
    the iterations of the whole search), so the search at iteration ``i`` is the same
    whatever time limit was given.

    ``params`` = (max_remove, max_string, noise, ratio_eps, max_rounds, ruin fraction,
    p_random, p_worst, restart, alpha_lo, alpha_hi, p_tour, max_tour, p_seed, cycle, mode,
    waypoint overhead, latency insertion scale, ruin scale, p_cluster, largest cluster
    dropped in multiples of the longest tour, p_overfill, largest overfill as a share of
    the budgets, whether the local search ends with the 2-for-1 exchange (not while
    overfilled): :func:`exchange_pass`, whether the restart is a kick): recreate ranks insertions by
    ``score ** alpha / added cost``, ``alpha`` uniform in [alpha_lo, alpha_hi], the cost
    being added time, or in mode 1 added score-weighted arrival times times the scale.
    ``stats[0]`` counts the iterations since the last new best or restart (it carries over
    between batches). The deadline (``pb[10]``) ends the batch early: an iteration it cuts
    short is dropped, uncounted. Returns the number of iterations that improved ``best``.
    """
    np.random.seed(seed)
    mark = pb[7]
    budgets = pb[1]
    true_budgets = budgets.copy()
    max_remove, max_string = int(params[0]), int(params[1])
    noise, ratio_eps, max_rounds = params[2], params[3], int(params[4])
    frac, p_random, p_worst, restart = params[5], params[6], params[7], params[8]
    cycle, mode, overhead = max(int(params[14]), 1), int(params[15]), params[16]
    lat = params[17] if mode == 1 else 0.0
    cur_score, cur_sec = score_of(cur, pb), secondary_of(cur, pb, mode, overhead)
    best_score, best_sec = score_of(best, pb), secondary_of(best, pb, mode, overhead)
    gains = 0
    clock = pb[10]
    for _ in range(n_iter):
        if out_of_time(clock, 0.0):
            break
        if stats[0] >= restart:
            copy_state(best, cur)
            stats[0] = 0
            if params[24] > 0.0 and need == -np.inf and len(cur[1]) > 1:
                # the restart is a kick: one tour of the best is emptied whatever its
                # length and rebuilt around the others (where tours crowd the same
                # clusters or regions, it goes elsewhere)
                mark[:] = 0
                clear_changes(pb)  # cur is the best: a local optimum
                ruin_tour(cur, pb, len(cur[4]))
                insert_all(cur, pb, noise, ratio_eps, 1.0, lat)
                local_search(cur, pb, buf, ratio_eps, max_rounds, True)
                cur_score, cur_sec = score_of(cur, pb), secondary_of(cur, pb, mode, overhead)
            else:
                cur_score, cur_sec = best_score, best_sec
        temp = temp0 * (1.0 - (stats[1] % cycle) / cycle)
        stats[0] += 1
        stats[1] += 1
        copy_state(cur, cand)
        mark[:] = 0
        if stats[1] > 1:
            # cur is a local optimum (the end of an iteration's local search): the
            # reference of the granular candidate sets
            clear_changes(pb)
        else:
            pb[13][...] = 1  # the search's first iteration: cur as the caller gave it
        # (no random draw without clusters: elsewhere the search is the one it was)
        if (
            params[19] > 0.0
            and np.random.random() < params[19]
            and ruin_cluster(cand, pb, max(params[12], params[20] * (cand[1].max() - 2)))
        ):
            # cluster move: drop a whole cluster, open another with a detour
            seed_insert(cand, pb, 10, ratio_eps, True)
        else:
            ruin(cand, pb, max_remove, max_string, frac, p_random, p_worst, params[11],
                 params[12], params[18])  # fmt: skip
            if np.random.random() < params[13]:
                seed_insert(cand, pb, 10, ratio_eps, False)
        alpha = params[9] + (params[10] - params[9]) * np.random.random()
        # overfill: recreate and shorten with budgets up to params[22] larger, then drop
        # the worst nodes of the tours left over budget and search again (a node that
        # fits only once its tour is re-ordered is otherwise never inserted)
        over = params[21] > 0.0 and np.random.random() < params[21]
        if over:
            budgets[:] = true_budgets * (1.0 + params[22] * np.random.random())
            pb[13][...] = 1  # every tour has more room
        insert_all(cand, pb, noise, ratio_eps, alpha, lat)
        exchange = params[23] > 0.0
        local_search(cand, pb, buf, ratio_eps, max_rounds, True, exchange and not over)
        if over:
            budgets[:] = true_budgets
            if repair(cand, pb) > 0:
                local_search(cand, pb, buf, ratio_eps, max_rounds, False, exchange)
        if clock[STOPPED] != 0.0:
            # the deadline cut this iteration short: it is dropped (not counted)
            budgets[:] = true_budgets
            stats[0] -= 1
            stats[1] -= 1
            break
        sc = score_of(cand, pb)
        if sc < need:
            continue
        sec = secondary_of(cand, pb, mode, overhead)
        if better(sc, sec, best_score, best_sec):
            # a new best is always taken, even when the annealing test on
            # ``weight * score - secondary`` would reject it (a node worth more time than
            # ``weight``): the search ranks by score first
            copy_state(cand, best)
            best_score, best_sec = sc, sec
            gains += 1
            stats[0] = 0
            copy_state(cand, cur)
            cur_score, cur_sec = sc, sec
            continue
        delta = weight * (sc - cur_score) - (sec - cur_sec)
        if delta >= 0.0 or (temp > 0.0 and np.random.random() < math.exp(delta / temp)):
            copy_state(cand, cur)
            cur_score, cur_sec = sc, sec
    return gains


# -- set-up: neighbour lists and bridges ----------------------------------------------------
@njit(cache=True, nogil=True)
def nearest_rows(near, k, lo, hi, out):
    """Rows ``lo..hi-1`` of the ``k`` nearest other nodes of every node, nearest first.

    One pass over each row, keeping the ``k`` best in a sorted buffer (ties to the lower
    index): O(n + k log n) per row on average, against a copy, a partition and a sort
    of the row in numpy (10,000 nodes: ~0.15 s against 0.6-1.8 s).
    """
    n = near.shape[1]
    val = np.empty(k)
    idx = np.empty(k, dtype=np.int64)
    for i in range(lo, hi):
        m = 0
        for j in range(n):
            if j == i:
                continue
            c = near[i, j]
            if m == k and c >= val[k - 1]:
                continue
            # insert (c, j) after the entries of value <= c (ties stay in index order)
            q = m if m < k else k - 1
            while q > 0 and val[q - 1] > c:
                if q < k:
                    val[q] = val[q - 1]
                    idx[q] = idx[q - 1]
                q -= 1
            val[q] = c
            idx[q] = j
            if m < k:
                m += 1
        out[i - lo, :m] = idx[:m]


@njit(cache=True, nogil=True)
def nearest_in_clusters(near, label, n_lab, take, lo, hi, out):
    """For rows ``lo..hi-1``: the nearest node of each of the ``take`` nearest other clusters.

    A cluster's distance is its nearest node's; ties go to the lower cluster index and
    the lower node index (as a stable sort would). One pass over each row.
    """
    n = near.shape[1]
    best = np.empty(n_lab)
    arg = np.empty(n_lab, dtype=np.int64)
    for i in range(lo, hi):
        best[:] = np.inf
        arg[:] = -1
        own = label[i]
        for j in range(n):
            c = label[j]
            if c != own and near[i, j] < best[c]:
                best[c] = near[i, j]
                arg[c] = j
        for c in range(n_lab):
            if arg[c] < 0 and c != own:
                # (an inf distance: as the first node of that cluster)
                for j in range(n):
                    if label[j] == c:
                        arg[c] = j
                        break
        best[own] = np.inf
        order = np.argsort(best, kind="mergesort")
        for q in range(take):
            out[i - lo, q] = arg[order[q]]
