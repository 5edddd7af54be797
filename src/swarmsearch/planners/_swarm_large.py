"""``swarm`` above :data:`LARGE_NODES` nodes: one dense search per region of a few UAVs.

The search of :mod:`swarmsearch.planners.swarm` works on n x n cost matrices, which at
100,000 nodes would need 80 GB. Above ``LARGE_NODES`` it runs instead on regions small
enough for them, one per group of UAVs:

1. **GB** on the whole instance, without any n x n matrix: on the numba grid
   (:class:`~swarmsearch.planners._nearest.GridNearest`, straight legs) or the k-d tree
   (:class:`~swarmsearch.planners._nearest.SpatialNearest`, airspace or terrain). It is
   the floor, so it may take the whole time limit (past it GB's tours fly home, still
   within their budgets: ``info["gb_cut_short"]``); the regions get what it leaves (at
   100,000 nodes and 50 UAVs GB takes 0.1-0.4 s on the grid, 7-16 s on the k-d tree).
2. **Sectors** (every UAV starts at the source, :data:`REGIONS` ``"sectors"``, and GB
   leaves something to gain): the nodes that count, in order of their angle seen from
   the source, cut into one sector per UAV holding a share in proportion to its range
   (:func:`_sectors`), each cut to the nodes its UAV can reach and fly home from. UAVs
   of neighbouring sectors are grouped while their nodes stay within a target size
   (``REGION_TARGET`` with ``iterations``, else from the time per node, ``REGION_RATE``:
   smaller regions when it is short, since a region's set-up is O(m^2) and its slice
   O(m)); a region is its group's sectors, cut to the nodes of the shortest round trips
   where it holds more than ``MAX_REGION`` or ``SECTOR_TRIM`` x its UAVs' share of GB's
   visits (and ``REGION_CAP`` x the target). Its search starts from nothing (its own
   seeds: GB, DP, ...); the UAVs of one left without time idle. If the union of the
   regions' tours is below GB's plan, GB's plan is the answer (``info["seed"]``).
3. **Regions from GB's tours** (start nodes elsewhere, e.g. a replan in flight, or
   ``REGIONS`` ``"gb"``): UAVs whose GB tours neighbour (by the angle of the tour's
   centroid from the source) are grouped within the target size. Every node on a GB
   tour belongs to its group; every other node that counts goes to the group whose
   angular sector holds it (``ASSIGN = "angle"``; or to the UAV whose tour passes
   nearest, ``"nearest"``: the same coverage, measured), if one of its UAVs can reach it
   and fly home. A region holds all its GB tours' nodes and, of the others, those nearest
   the visited nodes, up to ``REGION_CAP`` x the target or ``EXTRA`` x its GB nodes more,
   whichever is more. The regions are disjoint; a region's search that does not beat its
   GB tours keeps them.
4. **Searches.** Each region is a sub-instance (the source, the group's start nodes and
   the region's nodes; the same flight model: speeds, wind, airspace, terrain, waypoint
   time) planned by the dense search with the objective asked for, ``workers`` regions
   at once (``swarm``'s option; :data:`WORKERS` if not given), each in its own thread
   (the numba kernels release the GIL; every region has its own context and its own
   generator, drawn in region order before any search, so
   ``iterations`` runs give the same plan with one thread or two; a search's error is
   raised in the caller). A region's slice is a share, proportional to its size, of the
   thread-seconds left when a thread takes it up (each sub-search has its own clock; what
   one leaves unused goes to the next, and the regions with the least to gain go first; with
   the objective ``coverage`` a region with no node off its GB tours is not searched: it
   could add nothing, and its set-up, O(m^2), would take time from the others). A
   region whose search does not beat its GB tours (score, then time or latency) keeps
   them (regions from GB's tours); the plan is never below GB's.
5. The union of the regions' tours, mapped back to the instance's node ids, is the plan
   (feasible: disjoint regions, each tour within its UAV's budget).

What it cannot do: move nodes between regions (two groups whose regions touch never trade
their borders; nodes no region took stay unvisited). Sectors cut through whatever lies
across their borders (a cluster spanning two sectors is flown to by both UAVs). Regions
from GB's tours cost most where GB's tours interleave, measured on bench_large's
clustered 100,000-node field (50 UAVs, 30 s, groups of one UAV): a cluster GB touches is
touched by 12 UAVs on average, 153 of 167 by more than one, so one UAV's region holds
scattered pieces of many clusters (1.117 x GB, where sectors give 1.418); and a group
whose GB tours hold more than ``MAX_REGION`` nodes keeps them as they are (a fleet of
very few UAVs at 100,000 nodes). The cover-all objectives (``total-time``,
``makespan``) need the whole instance in one search: they are refused above
``LARGE_NODES`` (:class:`~swarmsearch.errors.UnsupportedError`).
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from swarmsearch.errors import UnsupportedError
from swarmsearch.instance import Instance
from swarmsearch.planners.greedy import greedy_best
from swarmsearch.planners.registry import Output

logger = logging.getLogger("swarmsearch")

#: Above this many nodes ``swarm`` decomposes (up to it, it plans on n x n matrices, as
#: before). At the boundary the two are level: uniform 10,000 nodes, 50 UAVs @30 s (GB
#: 28 %), dense 1.246 x GB (peak RSS 2.43 GiB), decomposed (2 regions) 1.272 (0.40 GiB).
LARGE_NODES = 10_000
#: Largest instance ``swarm`` accepts (measured: 100,000 nodes and 50 UAVs peak at ~0.5 GiB).
MAX_NODES = 100_000
#: Objectives the decomposition supports.
LARGE_OBJECTIVES = ("latency", "coverage")
#: UAVs per region (their GB tours neighbours by angle from the source); ``None``: as
#: many as fit in REGION_TARGET nodes.
GROUP: int | None = None
#: A group takes UAVs while their nodes stay within a target: REGION_TARGET nodes (with
#: ``iterations``), or with a time limit REGION_RATE x (seconds left after GB) / (nodes in
#: all regions), between REGION_TARGET / 6 and REGION_TARGET; a region holds at most
#: REGION_CAP x its target. Larger regions search better, smaller ones are quicker to
#: set up (O(m^2) in a slice of the time O(m)): uniform 20,000 nodes, 50 UAVs @30 s,
#: groups of 1, 5 and 10 UAVs (~400, ~1,700, ~3,200 nodes): 1.12, 1.24, 1.28 x GB, a
#: target of 3,000: 1.29; at 100,000 nodes @60 s (load 3-5) 3,000 gave 1.05 (a third
#: of the regions too short for their set-up, kept GB's), 1,500 gave 1.10; uniform 50,000
#: nodes, 50 UAVs @30 s (load 5-8): REGION_RATE 4e6, 2e6, 1e6: 1.095, 1.118, 1.138 x GB.
REGION_TARGET, REGION_RATE, REGION_CAP = 3000, 1.0e6, 1.6
#: A region always holds its GB tours' nodes and up to EXTRA x as many more, but never more
#: than MAX_REGION nodes (a group whose GB tours have more keeps them: 8 bytes x
#: MAX_REGION^2 = 288 MB a matrix). One-UAV regions gain at most the nodes off their GB
#: tours they hold: on bench_large's clustered 100,000 nodes the regions held 9,605 of the
#: 30,372 nodes GB leaves with EXTRA 0.25 (at most 1.138 x GB), 20,614 with 1.0. Measured
#: with two threads @30 s, EXTRA 0.25 -> 1.0, interleaved (load 4-9, one run each):
#: clustered 100k 1.057 -> 1.084, 50k 1.111 -> 1.140; clusters of varied sizes 50k 1.069
#: -> 1.111; corridors 50k 1.015 -> 1.030; holes 50k 1.056 -> 1.056; uniform 100k 1.132 ->
#: 1.115, 50k 1.154 -> 1.145 (larger regions, longer set-ups); @60 s clustered 100k 1.082
#: -> 1.108, uniform 100k 1.137 -> 1.132.
MAX_REGION, EXTRA = 6000, 1.0
#: How the regions are drawn when every UAV starts at the source: "sectors" (angular
#: sectors seen from the source, one per UAV; :func:`_sectors`) or "gb" (from GB's
#: tours, as with start nodes elsewhere). Sectors, measured against GB's tours on
#: bench_large's fields (50 UAVs, one UAV a region, two threads, ~1 s a region, every plan
#: checked): uniform 100k 1.358 x GB (GB's tours: 1.164), clustered 100k 1.418 (1.117),
#: uniform 50k 1.465 (1.195), corridors 50k 1.210 (1.03), holes 50k 1.408 (1.056), varied
#: 100k 1.284 (1.146); 20,000 nodes and 50 UAVs (three UAVs a region) uniform 1.465
#: (1.336), clustered 2.082 (1.328). GB's 50 tours from one source interleave (they all
#: take the nearest node left, first near the source, then wherever it is), so a region
#: built from them is scattered; a sector is compact, and in it GB or DP already makes a
#: petal the search polishes. Not always ahead with small regions: on a field of 6 tight
#: clusters, 800 nodes and 10 UAVs, regions of ~120 nodes (``tests``), GB's tours gave
#: 250 and sectors 244 (sectors cut each cluster between several UAVs).
REGIONS = "sectors"
#: From SECTOR_NODES nodes up to LARGE_NODES, where every UAV starts at the source and
#: the objective is coverage or latency, swarm decomposes too whenever the regions'
#: target size (from the limit, as below, before GB) is under the node count, i.e. it
#: would make two sectors' regions or more (:func:`decomposes`). Measured, one run each,
#: sectors against the dense search (bench_scale's fields, load ~2.5): @3 s 2,000 nodes
#: and 4 UAVs (two regions) uniform 1,235 / 1,225, gauss 1,249 / 1,216, holes 1,282 /
#: 1,236, corridor-S 1,383 / 1,257; @10 s uniform 5,000 (6 UAVs) 3,065 / 2,927, gauss
#: 5,000 3,385 / 3,251, uniform 10,000 (10 UAVs) 6,499 / 6,024; @30 s uniform 5,000
#: 3,040 / 2,997, uniform 10,000 6,569 / 6,193, gauss 10,000 6,515 / 6,333. One region
#: (2,000 nodes @30 s) is the dense search on fewer nodes: level (1,271 / 1,255, 1,303 /
#: 1,292), so the dense search stays there.
SECTOR_NODES = 2000
#: A sector region holds at most SECTOR_TRIM x its UAVs' share (by range) of the nodes GB
#: visits, or REGION_CAP x the target, whichever is more (the nodes of the shortest round
#: trips; ``None``: no cut): with few UAVs on many nodes a sector is far larger than a
#: tour, and its set-up, O(m^2), took the slice (bench_clock's field of 10,000 nodes and 3
#: UAVs @1 s: the regions fell back to GB). Measured, 3 x 3 km fields of 5,000 / 10,000
#: nodes, 3 / 6 UAVs, @1 / 3 s, seeds 0-1 (12 calls, load ~2.5): 36,227 -> 37,002 points
#: in all, 9 calls up (10,000 nodes, 3 UAVs @1 s: 2,236 -> 2,490, 2,262 -> 2,513), 2 down
#: (-23, -6). At 20,000-100,000 nodes and 50 UAVs nothing is cut.
SECTOR_TRIM: float | None = 2.0
#: How the nodes off the GB tours are shared: to the UAV whose tour passes nearest
#: ("nearest"), or to the group whose angular sector holds them ("angle").
ASSIGN = "angle"
#: A sub-search gets this share of its slice of the time left (the rest absorbs the
#: contract's slack of each sub-search); a slice shorter than MIN_SLICE s is not searched.
SLICE_SHARE, MIN_SLICE = 0.92, 0.02
#: Region searches run at once, each in its own thread (the numba kernels release the GIL;
#: every region has its own context and generator).
WORKERS = 2
#: Seconds (or a share of the limit, whichever is larger, but at most FINISH_CAP of the
#: limit) kept back for putting the plan together after the last region (with 0.05 s
#: whatever the limit, a call given 0.05 s cut GB short at once and returned no tour).
FINISH_SECONDS, FINISH_SHARE, FINISH_CAP = 0.05, 0.01, 0.2

#: ``solve(sub_instance, rng, time_limit, objective, iterations) -> Output``: the dense
#: search on one region (its own clock starts when it is called).
SubSolve = Callable[[Instance, np.random.Generator, float | None, str, int | None], Output]


def check_objective(instance: Instance, objective: str) -> None:
    """Refuse a cover-all objective above :data:`LARGE_NODES` nodes, naming those that work."""
    if instance.n > LARGE_NODES and objective not in LARGE_OBJECTIVES:
        raise UnsupportedError(
            f"swarm: objective {objective!r} needs one search over every node, which swarm "
            f"does on n x n cost matrices up to {LARGE_NODES} nodes; this instance has "
            f"{instance.n}: use objective {' or '.join(LARGE_OBJECTIVES)} (searched "
            "region by region)"
        )


def decomposes(
    instance: Instance, objective: str, time_limit: float | None, iterations: int | None
) -> bool:
    """Whether ``swarm`` plans ``instance`` region by region (:func:`plan_large`): above
    :data:`LARGE_NODES` nodes always; from :data:`SECTOR_NODES` on with two UAVs or more,
    every one at the source, objective coverage or latency, and a target region size below
    the node count (two regions or more)."""
    if instance.n > LARGE_NODES:
        return True
    if (
        REGIONS != "sectors"
        or instance.n < SECTOR_NODES
        or instance.n_uavs < 2  # one sector: the dense search itself
        or objective not in LARGE_OBJECTIVES
        or any(v != instance.source for v in instance.starts)
    ):
        return False
    target = REGION_TARGET
    if time_limit is not None and iterations is None:
        target = int(
            np.clip(REGION_RATE * time_limit / instance.n, REGION_TARGET // 6, REGION_TARGET)
        )
    return target < instance.n


@dataclasses.dataclass
class _Marks:
    """What a set of tours scores, flies and weighs in arrival times (planner's view)."""

    score: float
    time: float
    arrival: float  # sum of weight x arrival time over the counted visits

    def better_than(self, other: _Marks, objective: str) -> bool:
        """Ranked by score, then by time (coverage) or weighted arrivals (latency)."""
        tol = 1e-9 * max(1.0, abs(other.score))
        if self.score > other.score + tol:
            return True
        if self.score < other.score - tol:
            return False
        second = self.arrival if objective == "latency" else self.time
        first = other.arrival if objective == "latency" else other.time
        return second < first


def _marks(inst: Instance, uavs: list[int], tours: list[list[int]], weights: np.ndarray) -> _Marks:
    """:class:`_Marks` of UAV ``uavs[q]`` flying ``tours[q]`` in ``inst`` (global ids)."""
    score = total = arrival = 0.0
    seen: set[int] = set()
    for k, tour in zip(uavs, tours):
        idx = np.asarray(tour, dtype=np.intp)
        if len(idx) < 2:
            continue
        legs = inst.leg_times(inst.coords[idx[:-1]], inst.coords[idx[1:]], k)
        later = idx[1:]
        counts = (later != inst.source) & (later != idx[:-1])
        # reached after the legs and the waypoint time of every earlier arrival
        reach = np.cumsum(legs) + inst.waypoint_time * (np.cumsum(counts) - counts)
        total += float(legs.sum() + inst.waypoint_time * counts.sum())
        for v, t in zip(later.tolist(), reach.tolist()):
            if v not in seen and weights[v] > 0:
                seen.add(v)
                score += float(weights[v])
                arrival += float(weights[v]) * t
    return _Marks(score, total, arrival)


def _owners(
    instance: Instance, gb: list[list[int]], weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Each node's UAV (-1: none) and its distance to that UAV's GB tour's nodes.

    A node on a GB tour is its UAV's (distance 0); an unvisited node that counts goes to
    the UAV whose GB tour passes nearest (a k-d tree over the visited nodes) if that UAV
    can reach it and fly home. The source and the start nodes are nobody's.
    """
    n, s = instance.n, instance.source
    owner = np.full(n, -1, dtype=np.int64)
    for k, tour in enumerate(gb):
        owner[np.asarray(tour[1:-1], dtype=np.intp)] = k
    fixed = np.zeros(n, dtype=bool)
    fixed[s] = True
    fixed[list(instance.starts)] = True
    owner[fixed] = -1
    visited = np.flatnonzero(owner >= 0)
    free = np.flatnonzero((owner < 0) & ~fixed & (weights > 0))
    near = np.full(n, np.inf)
    near[visited] = 0.0
    if len(visited) and len(free):
        dist, nearest = cKDTree(instance.coords[visited]).query(instance.coords[free])
        who = owner[visited[nearest]]
        ok = np.zeros(len(free), dtype=bool)
        for k in np.unique(who).tolist():
            mine = np.flatnonzero(who == k)
            v = free[mine]
            there = instance.leg_times(instance.coords[instance.starts[k]], instance.coords[v], k)
            back = instance.leg_times(instance.coords[v], instance.coords[s], k)
            ok[mine] = there + instance.waypoint_time + back <= instance.budgets[k]
        owner[free[ok]] = who[ok]
        near[free] = dist
    return owner, near


def _centroid_angles(instance: Instance, gb: list[list[int]]) -> list[float]:
    """The angle of each GB tour's centroid seen from the source."""
    s = instance.coords[instance.source]
    out = []
    for tour in gb:
        d = instance.coords[np.asarray(tour, dtype=np.intp)].mean(axis=0) - s
        out.append(float(np.arctan2(d[1], d[0])))
    return out


def _by_angle(
    instance: Instance,
    gb: list[list[int]],
    groups: list[list[int]],
    owner: np.ndarray,
    near: np.ndarray,
) -> np.ndarray:
    """The owners with every node off the GB tours given to the group whose angular
    sector (seen from the source, between its tours' centroids) holds it, to a UAV of
    the group that can reach it and fly home (else to nobody)."""
    s = instance.source
    angle = _centroid_angles(instance, gb)
    bounds = [
        0.5 * (max(angle[k] for k in a) + min(angle[k] for k in b))
        for a, b in itertools.pairwise(groups)
    ]
    out = owner.copy()
    free = np.flatnonzero((near > 0) & np.isfinite(near))
    out[free] = -1
    d = instance.coords[free] - instance.coords[s]
    sector = np.searchsorted(np.asarray(bounds), np.arctan2(d[:, 1], d[:, 0]))
    for g, members in enumerate(groups):
        v = free[sector == g]
        for k in members:
            if not len(v):
                break
            there = instance.leg_times(instance.coords[instance.starts[k]], instance.coords[v], k)
            back = instance.leg_times(instance.coords[v], instance.coords[s], k)
            ok = there + instance.waypoint_time + back <= instance.budgets[k]
            out[v[ok]] = k
            v = v[~ok]
    return out


def _groups(
    instance: Instance, gb: list[list[int]], owner: np.ndarray, size: int | None, target: int
) -> list[list[int]]:
    """The UAVs in groups with neighbouring GB tours (by the angle of each tour's centroid
    seen from the source): ``size`` UAVs each, or (``None``) as many as fit in ``target``
    nodes."""
    count = np.bincount(owner[owner >= 0], minlength=instance.n_uavs)
    angle = _centroid_angles(instance, gb)
    order = sorted(range(instance.n_uavs), key=lambda k: (angle[k], k))
    return _pack(order, count.tolist(), size, target)


def _pack(order: list[int], count: list[int], size: int | None, target: int) -> list[list[int]]:
    """The UAVs of ``order`` in consecutive groups: ``size`` UAVs each, or (``None``) as many
    as fit in ``target`` nodes (UAV ``k`` bringing ``count[k]``; at least one a group)."""
    groups: list[list[int]] = []
    nodes = 0
    for k in order:
        if not groups or (
            len(groups[-1]) >= size if size is not None else nodes + count[k] > target
        ):
            groups.append([])
            nodes = 0
        groups[-1].append(k)
        nodes += int(count[k])
    return groups


def _ranges(instance: Instance) -> list[float]:
    """Each UAV's range: budget x airspeed (m)."""
    return [b * v for b, v in zip(instance.budgets, instance.speeds, strict=True)]


def floor_count(tours: list[list[int]]) -> int:
    """Nodes the tours visit (without their ends)."""
    return sum(max(0, len(t) - 2) for t in tours)


def _sectors(instance: Instance, weights: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Every node that counts in one angular sector per UAV, seen from the source.

    The nodes in order of their angle from the source (starting after the widest empty
    angle, so that no sector straddles it: a source inside the field has nodes all round),
    cut into consecutive sectors, UAV ``k`` taking the ``k``-th, each holding a share of
    the nodes in proportion to the UAV's range (budget x airspeed). A sector keeps the nodes
    its UAV can reach and fly home from (the flight model's leg times, the waypoint time).
    Returns the sectors and each node's round trip (``inf`` where nobody takes it).
    """
    s = instance.source
    counts = weights > 0
    counts[s] = False
    counts[list(instance.starts)] = False
    nodes = np.flatnonzero(counts)
    d = instance.coords[nodes] - instance.coords[s]
    angle = np.arctan2(d[:, 1], d[:, 0])
    order = np.argsort(angle, kind="stable")
    nodes, angle = nodes[order], angle[order]
    if len(nodes) > 1:
        gaps = np.diff(angle, append=angle[0] + 2.0 * np.pi)
        nodes = np.roll(nodes, -((int(np.argmax(gaps)) + 1) % len(nodes)))
    reach = np.array(_ranges(instance))
    cuts = np.round(np.cumsum(reach)[:-1] / reach.sum() * len(nodes)).astype(np.intp)
    trip = np.full(instance.n, np.inf)
    out = []
    for k, part in enumerate(np.split(nodes, cuts)):
        here = instance.coords[s]
        there = instance.leg_times(here, instance.coords[part], k)
        back = instance.leg_times(instance.coords[part], here, k)
        t = there + instance.waypoint_time + back
        ok = t <= instance.budgets[k]
        trip[part[ok]] = t[ok]
        out.append(part[ok])
    return out, trip


def _regions(
    owner: np.ndarray, near: np.ndarray, groups: list[list[int]], cap: int
) -> list[np.ndarray]:
    """Each group's nodes, cut to ``cap`` (or its GB tours' nodes and a quarter more) by
    dropping the unvisited ones farthest from the GB tours (never the tours' own nodes).
    Disjoint, without the source or any start node."""
    group_of = np.full(sum(map(len, groups)), -1)
    for g, members in enumerate(groups):
        group_of[members] = g
    label = np.where(owner >= 0, group_of[np.maximum(owner, 0)], -1)
    order = np.argsort(label, kind="stable")
    bounds = np.searchsorted(label[order], np.arange(len(groups) + 1))
    out = []
    for g in range(len(groups)):
        nodes = order[bounds[g] : bounds[g + 1]]
        own = int(np.count_nonzero(near[nodes] == 0))
        keep = max(cap, int(own * (1.0 + EXTRA)))
        if len(nodes) > keep:
            nodes = nodes[np.argsort(near[nodes], kind="stable")[:keep]]
        out.append(np.sort(nodes))
    return out


def _sub_instance(
    instance: Instance, uavs: list[int], nodes: np.ndarray
) -> tuple[Instance, np.ndarray]:
    """The instance of one region: the source (node 0), the UAVs' start nodes, ``nodes``.

    Returns the sub-instance and its node ids in ``instance``.
    """
    s = instance.source
    own_starts = [instance.starts[k] for k in uavs if instance.starts[k] != s]
    ids = np.concatenate([[s], np.unique(np.asarray(own_starts, dtype=np.int64)), nodes]).astype(
        np.int64
    )
    local = {int(v): q for q, v in enumerate(ids.tolist())}
    sub = instance.replace(
        coords=instance.coords[ids],
        source=0,
        budgets=[instance.budgets[k] for k in uavs],
        scores=instance.scores[ids],
        starts=[local[instance.starts[k]] for k in uavs],
        speeds=[instance.speeds[k] for k in uavs],
        takeoff_time=[instance.takeoff_time[k] for k in uavs],
        landing_time=[instance.landing_time[k] for k in uavs],
        name=f"{instance.name} (region)".strip(),
        meta=None,
    )
    return sub, ids


def plan_large(
    instance: Instance,
    rng: np.random.Generator,
    *,
    began: float,
    time_limit: float | None,
    objective: str,
    iterations: int | None,
    solve: SubSolve,
    weights: np.ndarray,
    group: int | None = None,
    record: Callable[[float, float], None] | None = None,
    workers: int | None = None,
) -> Output:
    """Plan a large instance region by region (the module docstring).

    Parameters
    ----------
    instance
        The planner's instance (budgets less take-off, landing and reserve).
    rng
        Seeds the sub-searches.
    began
        ``time.perf_counter()`` when the call began: ``time_limit`` counts from it.
    time_limit
        Seconds for the whole call (ignored with ``iterations``: each region's search
        then runs exactly that many iterations, and GB runs to its end).
    objective
        ``latency`` or ``coverage``.
    iterations
        Iterations of each region's search phases, or ``None``.
    solve
        The dense search on one region.
    weights
        What each node counts for (0 at the source and the start nodes).
    group
        UAVs per region.
    record
        Called with (score, weighted arrival sum) of the plan so far after each region
        (in the caller's thread).
    workers
        Region searches at once, each in its own thread (``None``: :data:`WORKERS`).
    """
    workers = WORKERS if workers is None else int(workers)
    if workers < 1:
        raise UnsupportedError(f"workers: must be at least 1, got {workers}")
    timed = time_limit is not None and iterations is None
    limit = float(time_limit) if time_limit is not None else 0.0
    end = began + limit
    finish = min(max(FINISH_SECONDS, FINISH_SHARE * limit), FINISH_CAP * limit)
    # GB is the floor: it may take the whole limit (only then are its tours cut short)
    gb_deadline = end - finish if timed else None
    gb_out = greedy_best(instance, rng=rng, time_limit=None, dense=False, deadline=gb_deadline)
    gb = [list(t) for t in gb_out.tours]
    gb_seconds = time.perf_counter() - began
    n_uavs, src = instance.n_uavs, instance.source
    floor = _marks(instance, list(range(n_uavs)), gb, weights)
    # sectors where every UAV starts at the source and GB leaves something to gain
    sectors = (
        REGIONS == "sectors"
        and all(v == src for v in instance.starts)
        and (objective != "coverage" or floor.score < float(weights.sum()) - 1e-9)
    )
    if sectors:
        parts, trip = _sectors(instance, weights)
        count = [len(p) for p in parts]
        assigned = max(1, sum(count))
    else:
        owner, near = _owners(instance, gb, weights)
        assigned = max(1, int(np.count_nonzero(owner >= 0)))
    target = REGION_TARGET
    if timed:
        left = end - finish - time.perf_counter()
        target = int(np.clip(REGION_RATE * left / assigned, REGION_TARGET // 6, REGION_TARGET))
    size = GROUP if group is None else group
    cap = int(REGION_CAP * target)
    if sectors:
        groups = _pack(list(range(n_uavs)), count, size, target)
        regions = []
        # a sector far larger than what its UAVs can visit (few UAVs, many nodes) is cut to
        # SECTOR_TRIM x their share of GB's visits, the nodes of the shortest round trips
        per_range = floor_count(gb) / max(1e-9, sum(_ranges(instance)))
        for uavs in groups:
            nodes = np.concatenate([parts[k] for k in uavs])
            keep = MAX_REGION
            if SECTOR_TRIM is not None:
                visits = per_range * sum(_ranges(instance)[k] for k in uavs)
                keep = min(keep, max(cap, int(SECTOR_TRIM * visits)))
            if len(nodes) > keep:
                nodes = nodes[np.argsort(trip[nodes], kind="stable")[:keep]]
            regions.append(np.sort(nodes))
        tours = [[instance.starts[k], src] for k in range(n_uavs)]  # none flies yet
        total = _Marks(0.0, 0.0, 0.0)
        sizes = [len(r) for r in regions]
    else:
        groups = _groups(instance, gb, owner, size, target)
        if ASSIGN == "angle":
            owner = _by_angle(instance, gb, groups, owner, near)
        regions = _regions(owner, near, groups, cap)
        tours = [list(t) for t in gb]
        total = floor
        # the regions with the fewest nodes off their GB tours first: they are the likeliest
        # to visit all they can before their slice ends, and what they leave goes to the
        # others
        sizes = [len(r) for r in regions]
        own = [sum(len(gb[k]) - 2 for k in uavs) for uavs in groups]
        order = sorted(
            range(len(groups)), key=lambda g: ((sizes[g] - own[g]) / max(1, sizes[g]), g)
        )
        groups, regions = [groups[g] for g in order], [regions[g] for g in order]
        # what a region's slice is in proportion to: its size, or 0 where it is not searched
        # (too large; or, for coverage, no node off its GB tours: nothing it could add)
        sizes = [
            sizes[g]
            if 0 < sizes[g] <= MAX_REGION and (objective != "coverage" or sizes[g] > own[g])
            else 0
            for g in order
        ]
    info: dict[str, Any] = {
        "objective": objective,
        "seed": "sectors" if sectors else "gb",
        "regions_from": "sectors" if sectors else "gb",
        "decomposed": len(groups),
        "gb_seconds": round(gb_seconds, 3),
        "region_target": target,
    }
    if gb_out.info and gb_out.info.get("cut_short"):
        info["gb_cut_short"] = True
    shown: list[_Marks] = []
    # what a region not searched (or not beating its tours) flies: its GB tours or nothing
    unsearched = "idle" if sectors else "gb"

    def show() -> None:
        """Report the best plan so far: the regions' tours or (sectors) GB's, if better."""
        best = floor if sectors and not total.better_than(floor, objective) else total
        if record is not None and (not shown or best.better_than(shown[-1], objective)):
            shown.append(best)
            record(best.score, best.arrival)

    show()
    # one generator per region, drawn in region order before any search: a region's plan
    # does not depend on which thread ends first (``iterations`` runs stay deterministic)
    gens = rng.spawn(len(groups))
    entries: list[dict[str, Any]] = [
        {"uavs": [k + 1 for k in uavs], "nodes": len(nodes)} for uavs, nodes in zip(groups, regions)
    ]
    info["regions"] = entries
    info["workers"] = workers

    def merge(g: int, out: Output, ids: np.ndarray) -> None:
        """Take region ``g``'s plan where it beats its GB tours (in the caller's thread)."""
        nonlocal total
        entry, uavs = entries[g], groups[g]
        found = [ids[np.asarray(t, dtype=np.intp)].tolist() for t in out.tours]
        before = _marks(instance, uavs, [tours[k] for k in uavs], weights)
        after = _marks(instance, uavs, found, weights)
        sub_info = out.info or {}
        if "iterations" in sub_info:  # a search (not GB in a sector short of time)
            entry["iterations"] = int(sub_info["iterations"])
            entry["seed"] = str(sub_info.get("seed", ""))
        if objective == "latency":
            entry["latency_phase"] = bool(sub_info.get("latency_phase"))
        if "set_up" in sub_info:
            entry["set_up"] = sub_info["set_up"]
        if after.better_than(before, objective):
            for k, t in zip(uavs, found):
                tours[k] = t
            entry["gain"] = after.score - before.score
            total = _Marks(
                total.score + after.score - before.score,
                total.time + after.time - before.time,
                total.arrival + after.arrival - before.arrival,
            )
            show()
        else:
            entry["kept"] = unsearched

    # up to ``workers`` regions at once, each search in its own thread (the kernels release
    # the GIL; every region has its own context); slices are handed out when a thread is
    # free, in proportion to the region's size, from the thread-seconds left: this
    # thread's time to the end plus what the running searches leave after their slices
    running: dict[Future[Output], tuple[int, np.ndarray, float]] = {}
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="swarm-region") as pool:
        try:
            g = 0
            while g < len(groups) or running:
                while g < len(groups) and len(running) < workers:
                    entry, uavs, nodes = entries[g], groups[g], regions[g]
                    if not sizes[g]:  # nothing to search (sectors: no node, its UAVs idle)
                        entry["kept"] = unsearched
                        g += 1
                        continue
                    share: float | None = None
                    stop = float("inf")
                    if timed:
                        now = time.perf_counter()
                        left = end - finish - now
                        spare = sum(max(0.0, end - finish - d) for _, _, d in running.values())
                        pool_left = (workers - len(running)) * max(0.0, left) + spare
                        share = SLICE_SHARE * pool_left * len(nodes) / max(1, sum(sizes[g:]))
                        share = min(share, SLICE_SHARE * left)
                        entry["at"] = round(now - began, 4)  # its slice began (s into the call)
                        if share < MIN_SLICE:  # (sectors: its UAVs idle; GB's plan if
                            # that leaves the union below it)
                            entry["limit"] = 0.0
                            entry["kept"] = unsearched
                            g += 1
                            continue
                        entry["limit"] = round(share, 4)
                        stop = now + share
                    sub, ids = _sub_instance(instance, uavs, nodes)
                    future = pool.submit(solve, sub, gens[g], share, objective, iterations)
                    running[future] = (g, ids, stop)
                    g += 1
                if not running:
                    continue
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in sorted(done, key=lambda f: running[f][0]):
                    index, ids, _ = running.pop(future)
                    merge(index, future.result(), ids)  # a search's error surfaces here
        except BaseException:
            for future in running:
                future.cancel()  # the running ones end at their slices' ends
            raise
    if sectors and floor.better_than(total, objective):  # never below GB's plan
        tours, info["seed"] = [list(t) for t in gb], "gb"
    info["kept_gb"] = sum("kept" in e for e in entries)
    info["iterations"] = sum(int(e.get("iterations", 0)) for e in info["regions"])
    if objective == "latency":
        # each region's search ran with objective latency: how many reached its latency
        # phase (every node its UAVs can reach visited, then the arrival times shortened)
        info["latency_phase"] = sum(bool(e.get("latency_phase")) for e in info["regions"])
    return Output(tours, info)
