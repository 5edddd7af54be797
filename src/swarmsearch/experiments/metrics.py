"""Metrics of one plan, as pure functions of the :class:`~swarmsearch.plan.Plan`.

Nothing here asks the planner: every figure is recomputed from the plan's tours and
its instance's flight times (:meth:`~swarmsearch.instance.Instance.travel_times`).

Battery level
    UAV ``k``'s battery level after ``t`` seconds of flight is ``1 - t / B(k)``
    (1 when full, 0 when the budget is spent). Walking the tour ``[v0, v1, ..., s]``
    the level at node ``v_m`` is ``1 - (c(v0, v1) + ... + c(v_{m-1}, v_m)) / B(k)``.
    The *low-battery point* of UAV ``k`` for a threshold ``q`` is the first node of its
    tour reached with a level strictly below ``q`` (the final return to ``s`` counts:
    a UAV that drops below ``q`` only on its last leg has its low-battery point at
    ``s``, distance 0). A UAV whose level never drops below ``q`` (or with no budget)
    has none. The paper's Fig. 7c/7d plot the distance from ``s`` of this point for
    ``q`` = 30 % and 25 %; :func:`low_battery_distance` reports its mean over the UAVs
    that have one, NaN if none has.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from swarmsearch.plan import Plan

#: Battery thresholds of the paper's Fig. 7c and 7d.
BATTERY_THRESHOLDS = (0.30, 0.25)


def coverage(plan: Plan) -> float:
    """Fraction of the instance's nodes on some tour (the source included)."""
    return len(plan.visited) / plan.instance.n


def runtime(plan: Plan) -> float:
    """Planner run time in seconds as measured by the front door (NaN if unknown)."""
    return math.nan if plan.runtime is None else float(plan.runtime)


def flight_times(plan: Plan) -> np.ndarray:
    """Flight time of each UAV's tour in seconds."""
    return np.array([plan.instance.path_time(t) for t in plan.tours])


def total_flight_time(plan: Plan) -> float:
    """Sum over the UAVs of their flight times in seconds."""
    return float(flight_times(plan).sum())


def mean_node_distance(plan: Plan) -> float:
    """Mean distance in metres from ``s`` of the distinct nodes on the tours (paper Fig. 7b).

    The source itself is left out (it is on every tour at distance 0); a node on
    several tours counts once. NaN when the tours visit no node but the source.

    Examples
    --------
    >>> from swarmsearch.instance import Instance
    >>> inst = Instance([[0, 0], [30, 40], [60, 80]], source=0, speed=1.0, budgets=[500.0])
    >>> mean_node_distance(Plan(inst, [[0, 1, 2, 0]]))
    75.0
    """
    inst = plan.instance
    nodes = plan.visited[plan.visited != inst.source]
    if len(nodes) == 0:
        return math.nan
    return float(inst.distances_from_source()[nodes].mean())


def elapsed_times(plan: Plan, k: int) -> np.ndarray:
    """Flight time in seconds at which UAV ``k`` reaches each node of its tour (0 at the start).

    From the instance's flight model: take-off before the first leg, each leg at the
    UAV's speed in the wind, the waypoint overhead at each arrival; landing after the
    last entry is not included.
    """
    inst = plan.instance
    tour = list(plan.tours[k])
    if not inst.flies(tour):
        return np.zeros(len(tour))
    idx = np.asarray(tour, dtype=np.intp)
    legs = inst.leg_times(inst.coords[idx[:-1]], inst.coords[idx[1:]], k)
    arrive = (idx[1:] != inst.source) & (idx[1:] != idx[:-1])
    steps = legs + inst.waypoint_time * arrive
    return np.concatenate([[0.0], inst.takeoff_time[k] + np.cumsum(steps)])


def battery_levels(plan: Plan, k: int) -> np.ndarray:
    """Battery level ``1 - elapsed / B(k)`` at each node of UAV ``k``'s tour.

    A UAV with a zero budget is full at its start and empty after any flight.
    """
    budget = plan.instance.budgets[k]
    elapsed = elapsed_times(plan, k)
    if budget <= 0:
        return np.where(elapsed > 0, -np.inf, 1.0)
    return 1.0 - elapsed / budget


def low_battery_node(plan: Plan, k: int, threshold: float) -> int | None:
    """The first node of UAV ``k``'s tour reached with a battery level below ``threshold``.

    ``None`` when the level never drops below it.
    """
    below = np.flatnonzero(battery_levels(plan, k) < threshold)
    if len(below) == 0:
        return None
    return plan.tours[k][int(below[0])]


def low_battery_distance(plan: Plan, threshold: float) -> float:
    """Mean over the UAVs of the distance from ``s`` of their low-battery point, in metres.

    UAVs whose battery never drops below ``threshold`` are left out; NaN if none does
    (paper Fig. 7c for 30 %, 7d for 25 %).

    Examples
    --------
    >>> from swarmsearch.instance import Instance
    >>> inst = Instance([[0, 0], [0, 40], [0, 80]], source=0, speed=1.0, budgets=[200.0])
    >>> plan = Plan(inst, [[0, 1, 2, 0]])  # battery 1.0, 0.8, 0.6, then 0.2 back at s
    >>> low_battery_distance(plan, 0.7), low_battery_distance(plan, 0.3)
    (80.0, 0.0)
    """
    dist = plan.instance.distances_from_source()
    points = [low_battery_node(plan, k, threshold) for k in range(len(plan.tours))]
    reached = [dist[v] for v in points if v is not None]
    if not reached:
        return math.nan
    return float(np.mean(reached))


def _join(values: np.ndarray | tuple[float, ...]) -> str:
    return ";".join(repr(float(v)) for v in values)


def plan_metrics(plan: Plan) -> dict[str, Any]:
    """Every metric of one plan as a flat row (lists joined with ``;``).

    Keys: ``nodes``, ``visited``, ``coverage``, ``runtime_s``, ``flight_total_s``,
    ``flight_mean_s``, ``flight_max_s``, ``budget_total_s``, ``tour_times_s``,
    ``budgets_s``, ``mean_node_distance_m``, ``battery30_distance_m``,
    ``battery25_distance_m``, ``feasible``.
    """
    times = flight_times(plan)
    inst = plan.instance
    row: dict[str, Any] = {
        "nodes": inst.n,
        "visited": len(plan.visited),
        "coverage": coverage(plan),
        "runtime_s": runtime(plan),
        "flight_total_s": float(times.sum()),
        "flight_mean_s": float(times.mean()),
        "flight_max_s": float(times.max()),
        "budget_total_s": float(sum(inst.budgets)),
        "tour_times_s": _join(times),
        "budgets_s": _join(inst.budgets),
        "mean_node_distance_m": mean_node_distance(plan),
    }
    for q in BATTERY_THRESHOLDS:
        row[f"battery{round(q * 100)}_distance_m"] = low_battery_distance(plan, q)
    row["feasible"] = plan.is_feasible()
    return row
