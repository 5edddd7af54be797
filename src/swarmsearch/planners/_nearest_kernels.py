"""Numba kernels of the grid-bucket nearest-unvisited search and of GB on it.

The nearest unvisited node by UAV ``k``'s arc cost (ties to the lowest index), without
any n x n matrix, for straight legs in still air or a uniform wind (no airspace, no
terrain: :class:`~swarmsearch.planners._nearest.GridNearest` decides). Each leg is timed
here with the operations of :func:`swarmsearch.flight.leg_times`, in the same order
(``hypot``, the wind triangle, the division), so the times are the same to the last bit
and so are the tours (``tests/test_nearest.py`` checks it against the dense matrix).

The grid: the unvisited nodes in square cells of side ``h`` (about two nodes a cell),
each cell's nodes in a segment of ``items`` (``start[c] .. start[c] + count[c]``), the
unvisited ones first: a visit swaps the node to the end of its cell's live part. When
half of the nodes the grid was built on are visited it is rebuilt over those left (the
cells grow: the search stays local around the visited holes).

A query times every live node in the rings of cells around the point, ring by ring, and
stops once no node beyond the rings searched can beat the best found: every such node is
at least ``r h`` away, so it takes at least ``r h / (airspeed + wind speed)`` plus the
waypoint time (with a margin of ``1e-9`` for rounding; a tie is searched, never cut).

The grid is a tuple ``grid = (xs, ys, fl, it, start, count, items, pos, cell, alive)``:
the node coordinates, ``fl = [x0, y0, h]``, ``it = [ncx, ncy, remaining, built_on]``,
the cells' segments, each node's slot in ``items`` and its cell, and whether each node
is unvisited. Hand-written (no library offers a numba-callable spatial index with
deletions); scipy's cKDTree is what :class:`~swarmsearch.planners._nearest.
SpatialNearest` uses, from Python, ~170 us a query.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Nodes per cell the grid is built for.
PER_CELL = 2.0
#: Relative margin of the stopping bound (rounding of the times and the cell indices).
MARGIN = 1e-9


@njit(cache=True, nogil=True)
def leg_time(ax, ay, bx, by, v, wx, wy):
    """Seconds from ``(ax, ay)`` to ``(bx, by)`` at airspeed ``v`` in wind ``(wx, wy)``,
    bit for bit as :func:`swarmsearch.flight.leg_times`."""
    dx = bx - ax
    dy = by - ay
    length = math.hypot(dx, dy)
    if wx == 0.0 and wy == 0.0:
        return length / v
    if length == 0.0:
        return 0.0
    ux = dx / length
    uy = dy / length
    along = wx * ux + wy * uy
    across = wx * uy - wy * ux
    across = across * across
    ground = math.sqrt(v * v - across) + along
    return length / ground


@njit(cache=True, nogil=True)
def new_grid(xs, ys, alive):
    """The grid over the nodes with ``alive`` set (the arrays are kept, not copied)."""
    n = len(xs)
    cap = 3 * (n // 2 + 1) + 4
    fl = np.zeros(3)
    it = np.zeros(4, dtype=np.int64)
    start = np.zeros(cap + 1, dtype=np.int64)
    count = np.zeros(cap, dtype=np.int64)
    items = np.zeros(n, dtype=np.int64)
    pos = np.full(n, -1, dtype=np.int64)
    cell = np.full(n, -1, dtype=np.int64)
    grid = (xs, ys, fl, it, start, count, items, pos, cell, alive)
    rebuild(grid)
    return grid


@njit(cache=True, nogil=True)
def rebuild(grid):
    """Re-cut the cells over the live nodes (about PER_CELL a cell)."""
    xs, ys, fl, it, start, count, items, pos, cell, alive = grid
    n = len(xs)
    live = 0
    x0 = y0 = math.inf
    x1 = y1 = -math.inf
    for v in range(n):
        if alive[v]:
            live += 1
            x0 = min(x0, xs[v])
            x1 = max(x1, xs[v])
            y0 = min(y0, ys[v])
            y1 = max(y1, ys[v])
    it[2] = live
    it[3] = live
    if live == 0:
        fl[0] = fl[1] = 0.0
        fl[2] = 1.0
        it[0] = it[1] = 1
        start[0] = start[1] = 0
        count[0] = 0
        return
    w, hgt = x1 - x0, y1 - y0
    target = max(1.0, live / PER_CELL)
    h = math.sqrt(w * hgt / target)
    # a thin field: cells no smaller than its length / target (at most 3 x target cells)
    h = max(h, max(w, hgt) / target)
    if not h > 0.0:
        h = 1.0
    ncx = int(w / h) + 1
    ncy = int(hgt / h) + 1
    fl[0], fl[1], fl[2] = x0, y0, h
    it[0], it[1] = ncx, ncy
    ncell = ncx * ncy
    count[:ncell] = 0
    for v in range(n):
        if alive[v]:
            cx = min(max(int((xs[v] - x0) / h), 0), ncx - 1)
            cy = min(max(int((ys[v] - y0) / h), 0), ncy - 1)
            c = cy * ncx + cx
            cell[v] = c
            count[c] += 1
        else:
            cell[v] = -1
            pos[v] = -1
    start[0] = 0
    for c in range(ncell):
        start[c + 1] = start[c] + count[c]
        count[c] = 0
    for v in range(n):  # in index order within each cell
        if alive[v]:
            c = cell[v]
            p = start[c] + count[c]
            items[p] = v
            pos[v] = p
            count[c] += 1


@njit(cache=True, nogil=True)
def visit(grid, v):
    """Mark node ``v`` visited (no-op if it is); rebuild once half the grid is visited."""
    it, start, count, items, pos, cell, alive = grid[3:]
    if not alive[v]:
        return
    alive[v] = False
    c = cell[v]
    last = start[c] + count[c] - 1
    p = pos[v]
    other = items[last]
    items[p] = other
    pos[other] = p
    items[last] = v
    pos[v] = last
    count[c] -= 1
    it[2] -= 1
    if 2 * it[2] < it[3]:
        rebuild(grid)


@njit(cache=True, nogil=True)
def _scan(grid, c, q, v, wx, wy, wp, source, towards, into_q, best, best_t):
    """The best of ``(best, best_t)`` and cell ``c``'s live nodes (see :func:`nearest`)."""
    xs, ys, items, start, count = grid[0], grid[1], grid[6], grid[4], grid[5]
    px, py = xs[q], ys[q]
    for p in range(start[c], start[c] + count[c]):
        u = items[p]
        if u == q:
            t = 0.0
        elif towards:
            t = leg_time(xs[u], ys[u], px, py, v, wx, wy) + into_q
        else:
            t = leg_time(px, py, xs[u], ys[u], v, wx, wy) + (wp if u != source else 0.0)
        if t < best_t or (t == best_t and u < best):
            best, best_t = u, t
    return best, best_t


@njit(cache=True, nogil=True)
def nearest(grid, q, v, wx, wy, wp, source, towards):
    """The live node nearest to node ``q`` for airspeed ``v`` and its arc cost.

    ``towards``: the live node from which ``q`` is reached soonest (the cost of the arc
    into ``q``). Ties go to the lowest index; ``(-1, inf)`` when none is left. Arc costs
    as :meth:`swarmsearch.instance.Instance.arc_cost`: the leg's time plus ``wp`` when
    the arc's head is not ``source``, 0 from a node to itself.
    """
    xs, ys, fl, it, alive = grid[0], grid[1], grid[2], grid[3], grid[9]
    if it[2] == 0:
        return -1, math.inf
    px, py = xs[q], ys[q]
    x0, y0, h = fl[0], fl[1], fl[2]
    ncx, ncy = it[0], it[1]
    cx = math.floor((px - x0) / h)
    cy = math.floor((py - y0) / h)
    # the least waypoint time any node left can add (the source's arcs have none)
    into_q = wp if q != source else 0.0
    least_extra = into_q if towards else (0.0 if alive[source] else wp)
    fastest = (v + math.hypot(wx, wy)) * (1.0 + MARGIN)
    last_ring = max(max(cx, ncx - 1 - cx), max(cy, ncy - 1 - cy))
    r = max(max(0, -cx), max(cx - (ncx - 1), max(-cy, cy - (ncy - 1))))
    best, best_t = -1, math.inf
    while r <= last_ring:
        for iy in range(max(cy - r, 0), min(cy + r, ncy - 1) + 1):
            if iy == cy - r or iy == cy + r:  # the ring's bottom or top row: all its cells
                for ix in range(max(cx - r, 0), min(cx + r, ncx - 1) + 1):
                    best, best_t = _scan(
                        grid, iy * ncx + ix, q, v, wx, wy, wp, source, towards, into_q, best, best_t
                    )
            else:  # a row between (r >= 1): the ring's two side cells, left then right
                for ix in (cx - r, cx + r):
                    if 0 <= ix <= ncx - 1:
                        best, best_t = _scan(
                            grid, iy * ncx + ix, q, v, wx, wy, wp, source, towards, into_q,
                            best, best_t,
                        )  # fmt: skip
        if best >= 0 and r * h * (1.0 - MARGIN) / fastest + least_extra > best_t:
            break
        r += 1
    return best, best_t


@njit(cache=True, nogil=True)
def greedy_rounds(grid, cur, times, active, speeds, budgets, wx, wy, wp, source, log, rounds):
    """Up to ``rounds`` rounds of GB (paper Alg. 2) from the state given; the rounds left.

    ``cur[k]`` is UAV ``k``'s last node, ``times[k]`` its path time, ``active[k]`` whether
    it still flies; ``log`` gets each step ``(k, j)`` at row ``log_len = log[-1, 0]``.
    Each active UAV in index order takes the nearest live node ``j`` if
    ``times[k] + c(i, j) + c(j, s) <= budgets[k]``, else retires. Returns the number of
    UAVs still active.
    """
    n_uavs = len(cur)
    still = 0
    for _ in range(rounds):
        still = 0
        for k in range(n_uavs):
            if not active[k]:
                continue
            i = cur[k]
            j, step = nearest(grid, i, speeds[k], wx, wy, wp, source, False)
            if j < 0:
                active[k] = False
                continue
            back = 0.0
            if j != source:
                back = leg_time(
                    grid[0][j], grid[1][j], grid[0][source], grid[1][source], speeds[k], wx, wy
                )
            if times[k] + step + back > budgets[k]:
                active[k] = False
                continue
            row = log[-1, 0]
            log[row, 0] = k
            log[row, 1] = j
            log[-1, 0] = row + 1
            cur[k] = j
            times[k] += step
            visit(grid, j)
            still += 1
        if still == 0:
            break
    return still
