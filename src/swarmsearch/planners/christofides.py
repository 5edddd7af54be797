"""The paper's Christofides variants, CV-OPT and CV-AX (Alg. 1).

K subtrees grow from the source concurrently, round robin over the UAVs: in its
turn UAV ``k`` takes its cheapest arc ``(i, j)`` with ``i`` in its subtree ``S_k``
and ``j`` in no subtree (Prim's step; ties to the lowest ``j``, then the lowest
``i``). While the subtree cost stays below a threshold the arc is accepted without
a check; past it the arc is accepted only if the Christofides tour of the extended
subtree fits the budget ``B(k)``, and otherwise the UAV retires.

Christofides tour of a subtree ``T`` from ``a`` (the UAV's start) to ``b`` (the
source): match the nodes of wrong degree parity (odd degree, with ``a`` and ``b``
toggled when they differ - Hoogeveen's path variant), take an Euler trail of
``T`` plus the matching from ``a`` to ``b``, and shortcut repeated nodes.

* **CV-OPT** - threshold ``B(k) / 2`` (a double-tree tour then fits) and an exact
  minimum-weight perfect matching: Edmonds' blossom algorithm in rustworkx
  (``max_weight_matching`` with maximum cardinality on integer weights
  ``W - round(c * 1e6)``; rustworkx is ~60x faster than networkx here).
* **CV-AX** - threshold ``B(k) / (1 + ln n)`` and the greedy matching (repeatedly
  match the closest free pair). The paper cites Wattenhofer & Wattenhofer (2004),
  an O(log n) approximation; we use greedy instead, whose ratio on metric costs is
  at most ``(4/3) n^{log2(3/2)}`` (Reingold & Tarjan, SIAM J. Comput. 10, 1981) and
  far better in practice, at O(m^2 log m) for ``m`` odd nodes. Since that ratio
  does not certify the ``1 + ln n`` threshold, a final CV-AX tour that would exceed
  its budget is replaced by the double-tree tour, which always fits below the
  threshold (counted in ``info["double_tree_fallbacks"]``; never seen in tests).

The budget check is exact in its decisions but cheap on average: the shortcut
tour never costs more than tree + matching (triangle inequality), so when the
subtree plus a *greedy* matching already fits, the Christofides tour fits too and
is not built; only otherwise is the real tour built and measured.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import networkx as nx
import numpy as np
import rustworkx as rx

from swarmsearch.instance import Instance
from swarmsearch.planners._nearest import SPATIAL_THRESHOLD
from swarmsearch.planners.registry import Output, register

Matching = Callable[[np.ndarray], list[tuple[int, int]]]


def greedy_matching(cost: np.ndarray) -> list[tuple[int, int]]:
    """Greedy perfect matching on a symmetric cost matrix of even size (local indices).

    Greedy (always match the closest free pair) is computed in rounds: every pair of
    mutual nearest free neighbours is a pair greedy takes, so each round matches all
    of them at once (ties go to the lowest index, so the result is deterministic).
    """
    m = len(cost)
    work = cost.astype(np.float64, copy=True)
    np.fill_diagonal(work, np.inf)
    free = np.arange(m)
    pairs: list[tuple[int, int]] = []
    while len(free):
        sub = work[np.ix_(free, free)]
        nearest = np.argmin(sub, axis=1)
        mutual = np.flatnonzero(
            (nearest[nearest] == np.arange(len(free))) & (np.arange(len(free)) < nearest)
        )
        pairs.extend(zip(free[mutual].tolist(), free[nearest[mutual]].tolist()))
        keep = np.ones(len(free), dtype=bool)
        keep[mutual] = False
        keep[nearest[mutual]] = False
        free = free[keep]
    return pairs


def exact_matching(cost: np.ndarray) -> list[tuple[int, int]]:
    """Minimum-weight perfect matching (Edmonds' blossom, rustworkx) on local indices."""
    m = len(cost)
    if m == 2:
        return [(0, 1)]
    iu, ju = np.triu_indices(m, 1)
    scaled = np.rint(cost[iu, ju] * 1e6).astype(np.int64)
    weights = (int(scaled.max()) + 1 - scaled).tolist()
    graph = rx.PyGraph()
    graph.add_nodes_from(range(m))
    graph.add_edges_from(list(zip(iu.tolist(), ju.tolist(), weights)))
    matched = rx.max_weight_matching(graph, max_cardinality=True, weight_fn=int)
    return sorted((min(a, b), max(a, b)) for a, b in matched)


def _costs(instance: Instance, k: int, v: int, js: Any = None) -> np.ndarray:
    """UAV ``k``'s symmetric edge costs from ``v`` to ``js`` (default all nodes).

    Leg time plus half the waypoint overhead at each end that is not the source: on a
    closed walk through the source every other node has two edge ends, so the walk
    costs its legs plus one overhead per node (:meth:`Instance.tour_time` less take-off
    and landing, which the front door takes off the budget). The costs stay metric.
    """
    times = instance.travel_times(v, js, k)
    w = instance.waypoint_time
    if not w:
        return times
    ids = np.arange(instance.n) if js is None else np.asarray(js, dtype=np.intp)
    ends = (ids != instance.source).astype(np.float64) + (v != instance.source)
    return times + 0.5 * w * ends


def _tour_cost(instance: Instance, k: int, tour: list[int]) -> float:
    return instance.path_time(tour, k) + instance.waypoint_time * instance.arrivals(tour)


class _Subtree:
    """One UAV's subtree: its nodes, edges, cost and Prim frontier."""

    def __init__(self, instance: Instance, k: int, start: int) -> None:
        s = instance.source
        self.k = k
        self.start = start
        self.nodes = [start] if start == s else [start, s]
        self.edges: list[tuple[int, int]] = [] if start == s else [(start, s)]
        self.cost = 0.0 if start == s else float(_costs(instance, k, start, [s])[0])
        self.best = np.full(instance.n, np.inf)
        self.parent = np.zeros(instance.n, dtype=np.intp)
        for v in sorted(self.nodes):
            self.absorb(instance, v)

    def absorb(self, instance: Instance, v: int) -> None:
        """Update the frontier with the arcs leaving the new node ``v``."""
        row = _costs(instance, self.k, v)
        better = (row < self.best) | ((row == self.best) & (v < self.parent))
        self.best[better] = row[better]
        self.parent[better] = v

    def add(self, instance: Instance, parent: int, j: int, arc: float) -> None:
        self.nodes.append(j)
        self.edges.append((parent, j))
        self.cost += arc
        self.absorb(instance, j)


def _wrong_parity(nodes: list[int], edges: list[tuple[int, int]], a: int, b: int) -> list[int]:
    degree = dict.fromkeys(nodes, 0)
    for u, v in edges:
        degree[u] += 1
        degree[v] += 1
    odd = {v for v, d in degree.items() if d % 2}
    if a != b:
        odd ^= {a, b}
    return sorted(odd)


def _match(instance: Instance, k: int, odd: list[int], matching: Matching) -> list[tuple[int, int]]:
    if not odd:
        return []
    if instance.n <= SPATIAL_THRESHOLD and not instance.waypoint_time:
        cost = instance.cost_matrix(k)[np.ix_(odd, odd)]
    else:
        cost = np.vstack([_costs(instance, k, v, odd) for v in odd])
    return [(odd[p], odd[q]) for p, q in matching(cost)]


def _matching_cost(instance: Instance, k: int, pairs: list[tuple[int, int]]) -> float:
    return float(sum(float(_costs(instance, k, u, [v])[0]) for u, v in pairs))


def christofides_tour(
    instance: Instance,
    nodes: list[int],
    edges: list[tuple[int, int]],
    a: int,
    matching: Matching,
    k: int = 0,
) -> list[int]:
    """Christofides walk of a tree from ``a`` to the source, shortcut to a simple tour."""
    b = instance.source
    if len(nodes) == 1:
        return [a, b]
    pairs = _match(instance, k, _wrong_parity(nodes, edges, a, b), matching)
    return _shortcut(euler_trail(edges + pairs, a), a, b)


def euler_trail(edges: list[tuple[int, int]], a: int) -> list[int]:
    """Euler circuit (or trail, when ``a`` has odd degree) of a multigraph, from ``a``.

    Hierholzer's algorithm on adjacency lists. Written here because networkx's
    ``eulerian_circuit`` copies the multigraph first and was 3/4 of CV's run time.
    """
    adjacency: dict[int, list[tuple[int, int]]] = {}
    for idx, (u, v) in enumerate(edges):
        adjacency.setdefault(u, []).append((v, idx))
        adjacency.setdefault(v, []).append((u, idx))
    used = [False] * len(edges)
    stack, trail = [a], []
    while stack:
        around = adjacency.get(stack[-1], [])
        while around and used[around[-1][1]]:
            around.pop()
        if around:
            u, idx = around.pop()
            used[idx] = True
            stack.append(u)
        else:
            trail.append(stack.pop())
    return trail[::-1]


def _shortcut(trail: list[int], a: int, b: int) -> list[int]:
    seen = {a, b}
    tour = [a]
    for v in trail:
        if v not in seen:
            seen.add(v)
            tour.append(v)
    tour.append(b)
    return tour


def double_tree_tour(
    instance: Instance, nodes: list[int], edges: list[tuple[int, int]], a: int
) -> list[int]:
    """Preorder walk of the tree from ``a``, visiting the branch holding the source last.

    It costs at most twice the tree, so it fits whenever the tree is within half the budget.
    """
    b = instance.source
    tree = nx.Graph()
    tree.add_nodes_from(nodes)
    tree.add_edges_from(edges)
    on_path = set(nx.shortest_path(tree, a, b)) if a != b else {a}
    order: list[int] = []
    stack, seen = [a], {a}
    while stack:
        v = stack.pop()
        order.append(v)
        children = [u for u in tree[v] if u not in seen]
        seen.update(children)
        # pushed first = popped last: the child towards the source, then by index
        stack.extend(sorted(children, key=lambda u: (u not in on_path, -u)))
    return _shortcut(order, a, b)


def _christofides_variant(
    instance: Instance, matching: Matching, threshold: Callable[[float], float]
) -> Output:
    n, s = instance.n, instance.source
    taken = np.zeros(n, dtype=bool)
    taken[s] = True
    taken[list(instance.starts)] = True
    penalty = np.where(taken, np.inf, 0.0)
    trees = [_Subtree(instance, k, start) for k, start in enumerate(instance.starts)]
    checks = 0
    active = list(range(instance.n_uavs))
    while active:
        still = []
        for k in active:
            tree = trees[k]
            frontier = tree.best + penalty
            j = int(np.argmin(frontier))
            if not np.isfinite(frontier[j]):
                continue
            arc = float(tree.best[j])
            parent = int(tree.parent[j])
            budget = instance.budgets[k]
            if tree.cost + arc >= threshold(budget):
                checks += 1
                nodes, edges = tree.nodes + [j], tree.edges + [(parent, j)]
                odd = _wrong_parity(nodes, edges, tree.start, s)
                greedy = _match(instance, k, odd, greedy_matching)
                if tree.cost + arc + _matching_cost(instance, k, greedy) > budget:
                    pairs = (
                        greedy
                        if matching is greedy_matching
                        else _match(instance, k, odd, matching)
                    )
                    tour = _shortcut(euler_trail(edges + pairs, tree.start), tree.start, s)
                    if _tour_cost(instance, k, tour) > budget:
                        continue
            tree.add(instance, parent, j, arc)
            penalty[j] = np.inf
            still.append(k)
        active = still
    tours, fallbacks = [], 0
    for k, tree in enumerate(trees):
        tour = christofides_tour(instance, tree.nodes, tree.edges, tree.start, matching, k)
        if _tour_cost(instance, k, tour) > instance.budgets[k]:
            tour = double_tree_tour(instance, tree.nodes, tree.edges, tree.start)
            fallbacks += 1
        tours.append(tour)
    return Output(tours, {"tour_checks": checks, "double_tree_fallbacks": fallbacks})


#: Size guards (``max_nodes``): the run time grows about 4x per doubling of the nodes and
#: the variants take no time limit. Measured on the shared 2-core machine (random nodes in
#: 2 x 3 km, 5 UAVs, 20-30 min): CV-OPT 1.4 s at 1,000 nodes, 4.3 s at 2,000, 17 s at
#: 4,000, 70 s at 8,000; CV-AX 0.7 s at 2,000, 2.4 s at 4,000, 9.7 s at 8,000. The guards
#: keep a run under about half a minute there (200,000 nodes ran over 300 s unguarded).
CV_OPT_MAX_NODES = 5_000
CV_AX_MAX_NODES = 10_000


@register(
    "cv-opt",
    "Christofides variant (paper Alg. 1) with exact blossom matching",
    max_nodes=CV_OPT_MAX_NODES,
    asymmetric=False,
)
def cv_opt(instance: Instance, **_: Any) -> Output:
    """CV-OPT: subtrees accepted freely below ``B(k)/2``, exact matching in the check."""
    return _christofides_variant(instance, exact_matching, lambda budget: budget / 2.0)


@register(
    "cv-ax",
    "Christofides variant (paper Alg. 1) with greedy approximate matching",
    asymmetric=False,
    max_nodes=CV_AX_MAX_NODES,
)
def cv_ax(instance: Instance, **_: Any) -> Output:
    """CV-AX: subtrees accepted freely below ``B(k)/(1 + ln n)``, greedy matching."""
    # at least 2: below B/2 the double-tree fallback fits (1 + ln n < 2 when n = 2)
    factor = max(2.0, 1.0 + math.log(instance.n))
    return _christofides_variant(instance, greedy_matching, lambda budget: budget / factor)
