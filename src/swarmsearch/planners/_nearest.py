"""Nearest unvisited node: the one query GB and DP are made of.

Two implementations with the same answers (nearest by flight time, ties broken by
lowest node index):

* :class:`DenseNearest` reads rows of the instance's cost matrix; it is the fastest
  for the paper's sizes (hundreds to a few thousand nodes).
* :class:`SpatialNearest` needs no n x n matrix: a k-d tree (``scipy.spatial.cKDTree``)
  over the nodes still unvisited, rebuilt when half of its nodes have been visited,
  answers the query with growing k-nearest searches. scipy's tree cannot delete
  points, which is why the rebuild-and-skip logic lives here.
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
        self._cost = instance.cost_matrix()
        self._penalty = np.where(visited, np.inf, 0.0)
        self.remaining = int(np.count_nonzero(~visited))

    def arc(self, i: int, j: int) -> float:
        """Flight time of the arc ``(i, j)``."""
        return float(self._cost[i, j])

    def nearest(self, i: int) -> int | None:
        """The unvisited node nearest to ``i``, or ``None`` when all are visited."""
        if self.remaining == 0:
            return None
        # argmin returns the first minimum: ties go to the lowest node index.
        return int(np.argmin(self._cost[i] + self._penalty))

    def visit(self, j: int) -> None:
        """Mark ``j`` visited."""
        if self._penalty[j] == 0.0:
            self._penalty[j] = np.inf
            self.remaining -= 1


class SpatialNearest:
    """Nearest unvisited node from a k-d tree, without any n x n matrix."""

    def __init__(self, instance: Instance, visited: np.ndarray) -> None:
        self._coords = instance.coords
        self._speed = instance.speed
        self._visited = visited.copy()
        self.remaining = int(np.count_nonzero(~visited))
        self._rebuild()

    def _rebuild(self) -> None:
        self._ids = np.flatnonzero(~self._visited)
        self._tree = cKDTree(self._coords[self._ids]) if len(self._ids) else None
        self._stale = 0

    def arc(self, i: int, j: int) -> float:
        """Flight time of the arc ``(i, j)``, computed as :meth:`Instance.travel_times` does."""
        d = self._coords[j] - self._coords[i]
        return float(np.hypot(d[0], d[1]) / self._speed)

    def nearest(self, i: int) -> int | None:
        """The unvisited node nearest to ``i``, or ``None`` when all are visited."""
        if self.remaining == 0 or self._tree is None:
            return None
        point = self._coords[i]
        size = len(self._ids)
        k = 8
        while True:
            k = min(k, size)
            dist, local = self._tree.query(point, k=k)
            dist, local = np.atleast_1d(dist), np.atleast_1d(local)
            free = ~self._visited[self._ids[local]]
            if free.any():
                radius = float(dist[np.argmax(free)])
                break
            if k == size:  # cannot happen while remaining > 0; kept as a guard
                return None
            k *= 4
        # The tree's distances may differ from ours in the last bit: take every node
        # within a hair of the first free one, then decide with our own flight times.
        cand = self._ids[self._tree.query_ball_point(point, radius * (1 + 1e-9) + 1e-9)]
        cand = cand[~self._visited[cand]]
        d = self._coords[cand] - point
        times = np.hypot(d[:, 0], d[:, 1]) / self._speed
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


def nearest_oracle(instance: Instance, visited: np.ndarray) -> DenseNearest | SpatialNearest:
    """The right nearest-unvisited structure for the instance's size."""
    if instance.n > SPATIAL_THRESHOLD:
        return SpatialNearest(instance, visited)
    return DenseNearest(instance, visited)
