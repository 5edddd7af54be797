"""The paper's two nearest-neighbour heuristics, GB (Alg. 2) and DP (Alg. 3).

Both are round robins over the UAVs in index order, built on one query, the
nearest unvisited node (ties to the lowest index), and both retire a UAV the first
time its test fails: they do not look further for a node that would still fit.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from swarmsearch.instance import Instance
from swarmsearch.planners._nearest import GridNearest, nearest_oracle
from swarmsearch.planners.registry import Output, register


def _initially_visited(instance: Instance) -> np.ndarray:
    visited = np.zeros(instance.n, dtype=bool)
    visited[instance.source] = True
    visited[list(instance.starts)] = True
    return visited


@register(
    "gb", "greedy best (paper Alg. 2): extend to the nearest unvisited node while it can fly home"
)
def greedy_best(
    instance: Instance, *, dense: bool | None = None, deadline: float | None = None, **_: Any
) -> Output:
    """GB: each UAV in turn extends its path to the nearest unvisited node ``j``.

    UAV ``k`` at node ``i`` with path time ``t`` takes ``j`` only if
    ``t + c(i, j) + c(j, s) <= B(k)``; otherwise it retires. The tour closes with the
    arc back to ``s``. ``dense`` picks the nearest-node structure (:func:`nearest_oracle`:
    the same tours either way). At ``deadline`` (a ``time.perf_counter()`` value) the
    tours stop growing and fly home, each still within its budget (``info["cut_short"]``).
    """
    s = instance.source
    oracle = nearest_oracle(instance, _initially_visited(instance), dense)
    if isinstance(oracle, GridNearest):  # the same rounds, in numba
        grown, cut = oracle.greedy(np.asarray(instance.budgets), deadline)
        return Output([path + [s] for path in grown], {"cut_short": True} if cut else None)
    paths = [[start] for start in instance.starts]
    times = [0.0] * instance.n_uavs
    active = list(range(instance.n_uavs))
    cut = False
    while active:
        if deadline is not None and time.perf_counter() >= deadline:
            cut = True
            break
        still = []
        for k in active:
            i = paths[k][-1]
            j = oracle.nearest(i, k)
            if j is None:
                continue
            step = oracle.arc(i, j, k)
            if times[k] + step + oracle.arc(j, s, k) > instance.budgets[k]:
                continue
            paths[k].append(j)
            times[k] += step
            oracle.visit(j)
            still.append(k)
        active = still
    return Output([path + [s] for path in paths], {"cut_short": True} if cut else None)


@register("dp", "dual path (paper Alg. 3): grow an outbound and a return path and join them")
def dual_path(instance: Instance, *, dense: bool | None = None, **_: Any) -> Output:
    """DP: each UAV grows an outbound path P1 from its start and a return path P2 from ``s``.

    In its turn UAV ``k`` adds the nearest unvisited node ``j`` to the end ``a`` of P1
    if ``|P1| + c(a, j) + |P2| + c(j, b) <= B(k)`` (``b`` the end of P2), then the
    nearest unvisited node to ``b`` under the symmetric test. A failed test retires
    the UAV. Tour = P1, the joining arc, P2 reversed. ``dense`` as in :func:`greedy_best`.
    """
    s = instance.source
    oracle = nearest_oracle(instance, _initially_visited(instance), dense)
    out_paths = [[start] for start in instance.starts]
    back_paths = [[s] for _ in instance.starts]
    out_times = [0.0] * instance.n_uavs
    back_times = [0.0] * instance.n_uavs

    def grow(
        k: int,
        grown: list[list[int]],
        grown_t: list[float],
        other: list[list[int]],
        other_t: list[float],
    ) -> bool:
        a, b = grown[k][-1], other[k][-1]
        # The return path P2 is flown from b back to s, so in wind its arcs are timed
        # in the direction of flight: growing P2 from b by j flies j -> b.
        j = oracle.nearest(a, k) if grown is out_paths else oracle.nearest_to(a, k)
        if j is None:
            return False
        if grown is out_paths:
            step, join = oracle.arc(a, j, k), oracle.arc(j, b, k)
        else:
            step, join = oracle.arc(j, a, k), oracle.arc(b, j, k)
        if grown_t[k] + step + other_t[k] + join > instance.budgets[k]:
            return False
        grown[k].append(j)
        grown_t[k] += step
        oracle.visit(j)
        return True

    active = list(range(instance.n_uavs))
    while active:
        active = [
            k
            for k in active
            if grow(k, out_paths, out_times, back_paths, back_times)
            and grow(k, back_paths, back_times, out_paths, out_times)
        ]
    return Output([p1 + p2[::-1] for p1, p2 in zip(out_paths, back_paths)])
