"""Plain re-statements of the paper's rules, written independently of the planners.

They are slow on purpose (no matrices, no spatial index): the tests compare the
planners' tours with these, step by step.
"""

from __future__ import annotations

import itertools
import math

import numpy as np


def arc(coords: np.ndarray, speed: float, i: int, j: int) -> float:
    dx, dy = coords[j] - coords[i]
    return float(np.hypot(dx, dy) / speed)


def nearest_unvisited(coords, speed, i, visited) -> int | None:
    best = None
    for j in range(len(coords)):
        if j in visited:
            continue
        key = (arc(coords, speed, i, j), j)
        if best is None or key < best:
            best = key
    return None if best is None else best[1]


def reference_gb(inst) -> list[list[int]]:
    """Paper Alg. 2, one UAV turn at a time."""
    c, v, s = inst.coords, inst.speed, inst.source
    visited = {s, *inst.starts}
    paths = [[p] for p in inst.starts]
    t = [0.0] * inst.n_uavs
    retired = [False] * inst.n_uavs
    while not all(retired):
        for k in range(inst.n_uavs):
            if retired[k]:
                continue
            i = paths[k][-1]
            j = nearest_unvisited(c, v, i, visited)
            if j is None or t[k] + arc(c, v, i, j) + arc(c, v, j, s) > inst.budgets[k]:
                retired[k] = True
                continue
            t[k] += arc(c, v, i, j)
            paths[k].append(j)
            visited.add(j)
    return [p + [s] for p in paths]


def reference_dp(inst) -> list[list[int]]:
    """Paper Alg. 3: outbound path then return path, each UAV in turn."""
    c, v, s = inst.coords, inst.speed, inst.source
    visited = {s, *inst.starts}
    p1 = [[p] for p in inst.starts]
    p2 = [[s] for _ in inst.starts]
    t1 = [0.0] * inst.n_uavs
    t2 = [0.0] * inst.n_uavs
    retired = [False] * inst.n_uavs
    while not all(retired):
        for k in range(inst.n_uavs):
            if retired[k]:
                continue
            for grow, gt, other, ot in ((p1, t1, p2, t2), (p2, t2, p1, t1)):
                a, b = grow[k][-1], other[k][-1]
                j = nearest_unvisited(c, v, a, visited)
                if j is None or gt[k] + arc(c, v, a, j) + ot[k] + arc(c, v, j, b) > inst.budgets[k]:
                    retired[k] = True
                    break
                gt[k] += arc(c, v, a, j)
                grow[k].append(j)
                visited.add(j)
    return [a + b[::-1] for a, b in zip(p1, p2)]


def leg_time(inst, k: int, a: int, b: int) -> float:
    """UAV ``k``'s time from node ``a`` to node ``b``: the wind triangle, stated plainly.

    The UAV holds the track from ``a`` to ``b`` at airspeed ``v`` in wind ``w``; along the
    unit track vector ``u`` its ground speed is ``g = w.u + sqrt(v^2 - (w x u)^2)``.
    """
    dx, dy = (float(c) for c in inst.coords[b] - inst.coords[a])
    length = math.hypot(dx, dy)
    if length == 0.0:
        return 0.0
    ux, uy = dx / length, dy / length
    wx, wy = inst.wind
    v = inst.speeds[k]
    ground = (wx * ux + wy * uy) + math.sqrt(v * v - (wx * uy - wy * ux) ** 2)
    return length / ground


def tour_time(inst, tour, k: int = 0) -> float:
    """Take-off, legs, waypoint overheads and landing of UAV ``k`` flying ``tour``."""
    tour = list(tour)
    if not tour or (tour[0] == inst.source and all(v == inst.source for v in tour)):
        return 0.0
    legs = math.fsum(leg_time(inst, k, a, b) for a, b in itertools.pairwise(tour))
    arrivals = sum(1 for a, b in itertools.pairwise(tour) if b != inst.source and b != a)
    return inst.takeoff_time[k] + legs + inst.waypoint_time * arrivals + inst.landing_time[k]


def best_path_time(inst, start: int, nodes: tuple[int, ...], k: int = 0) -> float:
    """Shortest time of UAV ``k`` from ``start`` through all ``nodes`` (any order) home."""
    s = inst.source
    best = math.inf
    for order in itertools.permutations(nodes):
        best = min(best, tour_time(inst, (start, *order, s), k))
    return best


def independent_violations(inst, tours) -> list[str]:
    """Feasibility re-checked here, without the Plan class or the instance's flight model."""
    problems = []
    for k, tour in enumerate(tours):
        if tour[0] != inst.starts[k] or tour[-1] != inst.source:
            problems.append(f"UAV {k}: bad ends {tour[0]}..{tour[-1]}")
        time = tour_time(inst, tour, k)
        if time > inst.budgets[k] * (1 + 1e-9) + 1e-9:
            problems.append(f"UAV {k}: {time} > {inst.budgets[k]}")
    return problems


def best_score(inst) -> float:
    """Highest total score of the distinct nodes the UAVs can visit within their budgets.

    Brute force: for each UAV every set of nodes it can fly (best order, from its start
    to the source, within its budget), then every combination of one set per UAV.
    """
    fixed = {inst.source, *inst.starts}
    free = [v for v in range(inst.n) if v not in fixed]
    subsets = [c for r in range(len(free) + 1) for c in itertools.combinations(free, r)]
    options = []
    for k, start in enumerate(inst.starts):
        budget = inst.budgets[k]
        fits = [set(sub) for sub in subsets if best_path_time(inst, start, sub) <= budget + 1e-9]
        options.append(fits)
    best = 0.0
    for choice in itertools.product(*options):
        best = max(best, math.fsum(inst.scores[v] for v in fixed.union(*choice)))
    return best


def can_cover_all(inst) -> bool:
    """Whether the UAVs can visit every node within their budgets (brute force).

    Every split of the free nodes among the UAVs, each share flown in its best order;
    budgets compared with the instance's own tolerance rule, as a planner must.
    """
    fixed = {inst.source, *inst.starts}
    free = [v for v in range(inst.n) if v not in fixed]
    for owner in itertools.product(range(inst.n_uavs), repeat=len(free)):
        shares = [tuple(v for v, o in zip(free, owner) if o == k) for k in range(inst.n_uavs)]
        if all(
            inst.within_budget(best_path_time(inst, inst.starts[k], share), k)
            for k, share in enumerate(shares)
        ):
            return True
    return False


def covering_budgets(inst) -> list[float]:
    """Budgets with which each UAV alone can visit every node (in index order) and get home."""
    out = []
    for start in inst.starts:
        order = [start, *(v for v in range(inst.n) if v not in (start, inst.source)), inst.source]
        out.append(tour_time(inst, order) + 1.0)
    return out
