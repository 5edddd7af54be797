"""Numba kernels of :mod:`swarmsearch.airspace`: segment/obstacle tests and min-plus steps.

Written as loops because the vectorised forms (shapely's ``intersects`` with or without
an ``STRtree``, or numpy orientation tests on every segment/edge pair) take 1-4 s for
the 180,000 legs of a 600-waypoint instance against 10 zones of 50 vertices, above the
1 s budget of the full cost matrix; a loop can stop at the first crossing.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def segment_blocked(
    px, py, qx, qy, ring_xy, ring_start, ring_stop, centre, radius
):  # pragma: no cover
    """Whether the segment ``(px, py) (qx, qy)`` crosses (or touches) an edge of a ring.

    The rings are closed vertex lists ``ring_xy[ring_start[r]:ring_stop[r]]`` (first
    vertex repeated last); ring ``r`` lies in the circle ``centre[r]``, ``radius[r]``,
    which is tested first (the distance from the centre to the segment).
    """
    dx, dy = qx - px, qy - py
    length2 = dx * dx + dy * dy
    for r in range(ring_start.shape[0]):
        cx, cy = centre[r, 0], centre[r, 1]
        t = 0.0
        if length2 > 0.0:
            t = ((cx - px) * dx + (cy - py) * dy) / length2
            t = min(1.0, max(0.0, t))
        fx, fy = px + t * dx - cx, py + t * dy - cy
        if fx * fx + fy * fy > radius[r] * radius[r]:
            continue
        s0 = ring_start[r]
        ax, ay = ring_xy[s0, 0], ring_xy[s0, 1]
        side_a = dx * (ay - py) - dy * (ax - px)
        for e in range(s0 + 1, ring_stop[r]):
            bx, by = ring_xy[e, 0], ring_xy[e, 1]
            side_b = dx * (by - py) - dy * (bx - px)
            if side_a * side_b <= 0.0:
                ex, ey = bx - ax, by - ay
                o3 = ex * (py - ay) - ey * (px - ax)
                o4 = ex * (qy - ay) - ey * (qx - ax)
                if o3 * o4 <= 0.0:
                    return True
            ax, ay, side_a = bx, by, side_b
    return False


@njit(cache=True, nogil=True)
def blocked(p, q, ring_xy, ring_start, ring_stop, centre, radius):  # pragma: no cover
    """:func:`segment_blocked` of each segment ``p[i] q[i]``."""
    out = np.zeros(p.shape[0], dtype=np.bool_)
    for i in range(p.shape[0]):
        out[i] = segment_blocked(
            p[i, 0], p[i, 1], q[i, 0], q[i, 1], ring_xy, ring_start, ring_stop, centre, radius
        )
    return out


@njit(cache=True, nogil=True)
def tangent(ax, ay, vx, vy, prev, nxt, u):  # pragma: no cover
    """Whether the line from ``(ax, ay)`` to vertex ``u`` at ``(vx, vy)`` is tangent
    to its obstacle there: both ring neighbours of ``u`` lie on one side of it."""
    dx, dy = vx - ax, vy - ay
    s1 = dx * (prev[u, 1] - vy) - dy * (prev[u, 0] - vx)
    s2 = dx * (nxt[u, 1] - vy) - dy * (nxt[u, 0] - vx)
    return s1 * s2 >= 0.0


@njit(cache=True, nogil=True)
def graph_edges(
    verts, prev, nxt, ring_xy, ring_start, ring_stop, centre, radius
):  # pragma: no cover
    """The reduced visibility graph: pairs ``i < j`` tangent at both ends, unblocked."""
    n = verts.shape[0]
    ei, ej = [], []
    for i in range(n):
        xi, yi = verts[i, 0], verts[i, 1]
        for j in range(i + 1, n):
            xj, yj = verts[j, 0], verts[j, 1]
            if not tangent(xi, yi, xj, yj, prev, nxt, j):
                continue
            if not tangent(xj, yj, xi, yi, prev, nxt, i):
                continue
            if segment_blocked(xi, yi, xj, yj, ring_xy, ring_start, ring_stop, centre, radius):
                continue
            ei.append(i)
            ej.append(j)
    return np.array(ei, dtype=np.intp), np.array(ej, dtype=np.intp)


@njit(cache=True, nogil=True)
def sight(
    pts, bad, verts, prev, nxt, ring_xy, ring_start, ring_stop, centre, radius
):  # pragma: no cover
    """For each point (not ``bad``), the vertices it sees tangentially and their
    distances, as ``(idx, dist)`` of shape ``(m, w)`` padded with 0 and inf."""
    m, n = pts.shape[0], verts.shape[0]
    hits = np.zeros((m, n), dtype=np.bool_)
    counts = np.zeros(m, dtype=np.intp)
    for a in range(m):
        if bad[a]:
            continue
        ax, ay = pts[a, 0], pts[a, 1]
        for u in range(n):
            vx, vy = verts[u, 0], verts[u, 1]
            if not tangent(ax, ay, vx, vy, prev, nxt, u):
                continue
            if segment_blocked(ax, ay, vx, vy, ring_xy, ring_start, ring_stop, centre, radius):
                continue
            hits[a, u] = True
            counts[a] += 1
    w = max(1, counts.max()) if m else 1
    idx = np.zeros((m, w), dtype=np.intp)
    dist = np.full((m, w), np.inf)
    for a in range(m):
        k = 0
        for u in range(n):
            if hits[a, u]:
                idx[a, k] = u
                dist[a, k] = np.hypot(verts[u, 0] - pts[a, 0], verts[u, 1] - pts[a, 1])
                k += 1
    return idx, dist


@njit(cache=True, nogil=True)
def path_times(order, pred, edge_time):  # pragma: no cover
    """``T[u, v]``: the sum of ``edge_time`` along the shortest-path tree of each ``u``
    (``order[u]`` its vertices by distance, ``pred[u]`` their predecessors)."""
    n = order.shape[0]
    t = np.full((n, n), np.inf)
    for u in range(n):
        t[u, u] = 0.0
        for rank in range(1, n):
            v = order[u, rank]
            p = pred[u, v]
            if p >= 0:
                t[u, v] = t[u, p] + edge_time[p, v]
    return t


@njit(cache=True, nogil=True)
def reach(need, idx, dist, graph):  # pragma: no cover
    """``C[r, v] = min over slots s of dist[need[r], s] + graph[idx[need[r], s], v]``
    and the vertex ``u`` achieving it (the first minimum in slot order)."""
    n = graph.shape[0]
    out = np.full((need.shape[0], n), np.inf)
    via = np.zeros((need.shape[0], n), dtype=np.intp)
    for r in range(need.shape[0]):
        a = need[r]
        for s in range(idx.shape[1]):
            d = dist[a, s]
            if not np.isfinite(d):
                continue
            u = idx[a, s]
            for v in range(n):
                c = d + graph[u, v]
                if c < out[r, v]:
                    out[r, v] = c
                    via[r, v] = u
    return out, via


@njit(cache=True, nogil=True)
def finish(pos, ib, idx, dist, reach_to):  # pragma: no cover
    """For each leg ``l``: ``min over slots s of reach_to[pos[l], idx[ib[l], s]] +
    dist[ib[l], s]`` and the vertex achieving it (the first minimum)."""
    m = pos.shape[0]
    length = np.full(m, np.inf)
    last = np.zeros(m, dtype=np.intp)
    for i in range(m):
        b = ib[i]
        for s in range(idx.shape[1]):
            d = dist[b, s]
            if not np.isfinite(d):
                continue
            v = idx[b, s]
            c = reach_to[pos[i], v] + d
            if c < length[i]:
                length[i] = c
                last[i] = v
    return length, last
