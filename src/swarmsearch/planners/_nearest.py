"""Nearest unvisited node: the one query GB and DP are made of.

Two implementations with the same answers (nearest by UAV ``k``'s arc cost, i.e. its
flight time in the instance's flight model, ties broken by lowest node index):

* :class:`DenseNearest` reads rows of the instance's cost matrices (one per UAV
  speed); it is the fastest for the paper's sizes (hundreds to a few thousand nodes).
* :class:`SpatialNearest` needs no n x n matrix: a k-d tree (``scipy.spatial.cKDTree``)
  over the nodes still unvisited, rebuilt when half of its nodes have been visited,
  answers the query with growing k-nearest searches. scipy's tree cannot delete
  points, which is why the rebuild-and-skip logic lives here. In wind, or with legs
  routed around no-fly zones, the nearest node by distance need not be the nearest by
  time: every node whose distance could still beat the nearest one's time at the best
  ground speed (airspeed + wind) is timed exactly. It serves every flight model.
* :class:`GridNearest` is the same search in numba over a grid of buckets
  (:mod:`swarmsearch.planners._nearest_kernels`), for straight legs in still air or a
  uniform wind (no airspace, no terrain), with the legs timed as
  :func:`swarmsearch.flight.leg_times` times them, bit for bit; GB runs whole in numba
  on it (:meth:`GridNearest.greedy`): 20-90 x faster than on the k-d tree at
  20,000-100,000 nodes and 50 UAVs, DP 9-19 x (``benchmarks/results/nearest.md``).
"""

from __future__ import annotations

import time

import numpy as np
from scipy.spatial import cKDTree

from swarmsearch.instance import Instance

#: Above this many nodes GB and DP switch from the dense matrix to the grid (or the k-d tree).
SPATIAL_THRESHOLD = 4000
#: Whether :class:`GridNearest` serves the instances it can (``False``: the k-d tree serves
#: all; ``benchmarks/bench_nearest.py`` times one against the other).
USE_GRID = True


class DenseNearest:
    """Nearest unvisited node from rows of the dense cost matrix."""

    def __init__(self, instance: Instance, visited: np.ndarray) -> None:
        self._cost = [instance.cost_matrix(k) for k in range(instance.n_uavs)]
        # With symmetric legs the arc costs to and from a node differ only by the
        # constant waypoint overhead, so "nearest to" is "nearest from".
        self._symmetric = instance.symmetric
        self._penalty = np.where(visited, np.inf, 0.0)
        self.remaining = int(np.count_nonzero(~visited))

    def arc(self, i: int, j: int, k: int) -> float:
        """UAV ``k``'s arc cost of ``(i, j)``."""
        return float(self._cost[k][i, j])

    def nearest(self, i: int, k: int) -> int | None:
        """The unvisited node nearest to ``i`` for UAV ``k``, or ``None`` when all are visited."""
        if self.remaining == 0:
            return None
        # argmin returns the first minimum: ties go to the lowest node index.
        return int(np.argmin(self._cost[k][i] + self._penalty))

    def nearest_to(self, i: int, k: int) -> int | None:
        """The unvisited node from which UAV ``k`` reaches ``i`` soonest (or ``None``)."""
        if self._symmetric:
            return self.nearest(i, k)
        if self.remaining == 0:
            return None
        return int(np.argmin(self._cost[k][:, i] + self._penalty))

    def visit(self, j: int) -> None:
        """Mark ``j`` visited."""
        if self._penalty[j] == 0.0:
            self._penalty[j] = np.inf
            self.remaining -= 1


class SpatialNearest:
    """Nearest unvisited node from a k-d tree, without any n x n matrix."""

    def __init__(self, instance: Instance, visited: np.ndarray) -> None:
        self._instance = instance
        self._coords = instance.coords
        self._visited = visited.copy()
        self.remaining = int(np.count_nonzero(~visited))
        self._rebuild()

    def _rebuild(self) -> None:
        self._ids = np.flatnonzero(~self._visited)
        self._tree = cKDTree(self._coords[self._ids]) if len(self._ids) else None
        self._stale = 0

    def arc(self, i: int, j: int, k: int) -> float:
        """UAV ``k``'s arc cost of ``(i, j)``, from :meth:`Instance.arc_cost`."""
        return self._instance.arc_cost(k, i, j)

    def _times(self, k: int, i: int, cand: np.ndarray, towards: bool = False) -> np.ndarray:
        """Arc costs from ``i`` to each candidate (``towards``: from each candidate to ``i``)."""
        inst = self._instance
        if towards:
            times = inst.leg_times(inst.coords[cand], inst.coords[i], k)
            return times + (inst.waypoint_time if i != inst.source else 0.0)
        times = inst.travel_times(i, cand, k)
        return times + np.where(cand != inst.source, inst.waypoint_time, 0.0)

    def nearest_to(self, i: int, k: int) -> int | None:
        """The unvisited node from which UAV ``k`` reaches ``i`` soonest (or ``None``)."""
        return self._query(i, k, towards=not self._instance.symmetric)

    def nearest(self, i: int, k: int) -> int | None:
        """The unvisited node nearest to ``i`` for UAV ``k``, or ``None`` when all are visited."""
        return self._query(i, k, towards=False)

    def _query(self, i: int, k: int, towards: bool) -> int | None:
        if self.remaining == 0 or self._tree is None:
            return None
        point = self._coords[i]
        size = len(self._ids)
        count = 8
        while True:
            count = min(count, size)
            dist, local = self._tree.query(point, k=count)
            dist, local = np.atleast_1d(dist), np.atleast_1d(local)
            free = ~self._visited[self._ids[local]]
            if free.any():
                radius = float(dist[np.argmax(free)])
                break
            if count == size:  # cannot happen while remaining > 0; kept as a guard
                return None
            count *= 4
        # The tree's distances may differ from ours in the last bit: take every node
        # within a hair of the first free one, then decide with our own flight times.
        inst = self._instance
        if not inst.calm or inst.airspace is not None or inst.vertical is not None:
            # No node farther than (time of the nearest) x (fastest ground speed) can
            # be reached sooner (a leg routed around a zone is only longer than the
            # straight line, a climb only slows it): widen the ball to that distance.
            first = self._ids[local[np.argmax(free)]]
            fastest = inst.speeds[k] + float(np.hypot(*inst.wind))
            nearest_time = float(self._times(k, i, np.array([first]), towards)[0])
            radius = max(radius, nearest_time * fastest)
        cand = self._ids[self._tree.query_ball_point(point, radius * (1 + 1e-9) + 1e-9)]
        cand = cand[~self._visited[cand]]
        times = self._times(k, i, cand, towards)
        best = times.min()
        return int(cand[times == best].min())

    def visit(self, j: int) -> None:
        """Mark ``j`` visited; rebuild the tree once half of it is visited."""
        if self._visited[j]:
            return
        self._visited[j] = True
        self.remaining -= 1
        self._stale += 1
        if self._stale * 2 > len(self._ids):
            self._rebuild()


class GridNearest:
    """Nearest unvisited node from a numba grid of buckets (straight legs only).

    The same answers as :class:`DenseNearest`; only for instances :meth:`serves`.
    """

    def __init__(self, instance: Instance, visited: np.ndarray) -> None:
        from swarmsearch.planners import _nearest_kernels as kern

        if not self.serves(instance):
            raise ValueError("GridNearest times straight legs only (no airspace, no terrain)")
        self._kern = kern
        self._instance = instance
        coords = instance.coords
        self._grid = kern.new_grid(
            np.ascontiguousarray(coords[:, 0], dtype=np.float64),
            np.ascontiguousarray(coords[:, 1], dtype=np.float64),
            ~np.asarray(visited, dtype=bool),
        )
        self._speeds = np.asarray(instance.speeds, dtype=np.float64)
        self._wind = (float(instance.wind[0]), float(instance.wind[1]))
        self._wp = float(instance.waypoint_time)

    @staticmethod
    def serves(instance: Instance) -> bool:
        """Whether every leg of ``instance`` is straight and timed by the wind triangle alone."""
        return instance.airspace is None and instance.vertical is None

    @property
    def remaining(self) -> int:
        """Nodes not visited yet."""
        return int(self._grid[3][2])

    def arc(self, i: int, j: int, k: int) -> float:
        """UAV ``k``'s arc cost of ``(i, j)`` (as :meth:`Instance.arc_cost`, bit for bit)."""
        if i == j:
            return 0.0
        xs, ys = self._grid[0], self._grid[1]
        leg = self._kern.leg_time(xs[i], ys[i], xs[j], ys[j], self._speeds[k], *self._wind)
        return float(leg) + (self._wp if j != self._instance.source else 0.0)

    def _query(self, i: int, k: int, towards: bool) -> int | None:
        s = self._instance.source
        j, _ = self._kern.nearest(self._grid, i, self._speeds[k], *self._wind, self._wp, s, towards)
        return None if j < 0 else int(j)

    def nearest(self, i: int, k: int) -> int | None:
        """The unvisited node nearest to ``i`` for UAV ``k``, or ``None`` when all are visited."""
        return self._query(i, k, False)

    def nearest_to(self, i: int, k: int) -> int | None:
        """The unvisited node from which UAV ``k`` reaches ``i`` soonest (or ``None``)."""
        return self._query(i, k, not self._instance.symmetric)

    def visit(self, j: int) -> None:
        """Mark ``j`` visited."""
        self._kern.visit(self._grid, j)

    def greedy(
        self, budgets: np.ndarray, deadline: float | None = None
    ) -> tuple[list[list[int]], bool]:
        """GB's paths (each from its UAV's start, without the return to the source) from
        the nodes unvisited now, and whether ``deadline`` cut them short.

        The rounds of :func:`~swarmsearch.planners.greedy.greedy_best`, run in numba a
        chunk of :data:`GREEDY_CHUNK` rounds at a time (the deadline is read between
        chunks, as GB reads it between rounds).
        """
        inst = self._instance
        n_uavs = inst.n_uavs
        cur = np.asarray(inst.starts, dtype=np.int64)
        times = np.zeros(n_uavs)
        active = np.ones(n_uavs, dtype=bool)
        log = np.zeros((inst.n + 1, 2), dtype=np.int64)
        budgets = np.asarray(budgets, dtype=np.float64)
        cut = False
        while True:
            if deadline is not None and time.perf_counter() >= deadline:
                cut = bool(active.any())
                break
            still = self._kern.greedy_rounds(
                self._grid,
                cur,
                times,
                active,
                self._speeds,
                budgets,
                *self._wind,
                self._wp,
                inst.source,
                log,
                GREEDY_CHUNK,
            )
            if still == 0:
                break
        paths = [[int(v)] for v in inst.starts]
        for k, j in log[: int(log[-1, 0])].tolist():
            paths[k].append(j)
        return paths, cut


#: Rounds of GB between two reads of the deadline (50 UAVs: ~1-5 ms of work).
GREEDY_CHUNK = 32


def nearest_oracle(
    instance: Instance, visited: np.ndarray, dense: bool | None = None
) -> DenseNearest | SpatialNearest | GridNearest:
    """The right nearest-unvisited structure for the instance's size, or as ``dense`` says.

    (All give the same answers; ``dense=True`` suits a caller that has the cost matrices
    anyway, ``dense=False`` one that cannot wait for them. Without a matrix the grid
    serves straight legs, the k-d tree the rest: legs routed around no-fly zones, terrain.)
    """
    if dense is False or (dense is None and instance.n > SPATIAL_THRESHOLD):
        if USE_GRID and GridNearest.serves(instance):
            return GridNearest(instance, visited)
        return SpatialNearest(instance, visited)
    return DenseNearest(instance, visited)
