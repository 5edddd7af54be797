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
  ground speed (airspeed + wind) is timed exactly.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from swarmsearch.instance import Instance

#: Above this many nodes GB and DP switch from the dense matrix to the k-d tree.
SPATIAL_THRESHOLD = 4000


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


def nearest_oracle(
    instance: Instance, visited: np.ndarray, dense: bool | None = None
) -> DenseNearest | SpatialNearest:
    """The right nearest-unvisited structure for the instance's size, or as ``dense`` says.

    (Both give the same answers; ``dense=True`` suits a caller that has the cost matrices
    anyway, ``dense=False`` one that cannot wait for them.)
    """
    if dense is False or (dense is None and instance.n > SPATIAL_THRESHOLD):
        return SpatialNearest(instance, visited)
    return DenseNearest(instance, visited)
