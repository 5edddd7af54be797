"""General routing solvers as baselines: PyVRP and OR-Tools, both optional.

Both solve the same prize-collecting model: one vehicle per UAV from its start node to
the source, a distance limit of its budget, and every other node optional with a prize
(PyVRP) or a drop penalty (OR-Tools) large enough that one node outweighs any amount of
flying, scaled by the node's score. Flight times are scaled to integer milliseconds and
rounded *up* (budgets down), so a plan within the integer limits is within the real ones;
the front door's plan checks apply as for every planner.

Install them with ``pip install swarmsearch[baselines]``; the planners are registered
either way and raise :class:`~swarmsearch.errors.UnsupportedError` without them.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from swarmsearch.errors import UnsupportedError
from swarmsearch.instance import Instance
from swarmsearch.planners.registry import Output, register

logger = logging.getLogger("swarmsearch")

#: Integer units per second of flight time.
SCALE = 1000


def _require(module: str, name: str) -> Any:
    try:
        return __import__(module, fromlist=["_"])
    except ImportError:
        raise UnsupportedError(
            f"the {name} planner needs {module}: pip install swarmsearch[baselines]"
        ) from None


def _integer_costs(instance: Instance) -> np.ndarray:
    """Flight times in integer milliseconds, rounded up."""
    return np.ceil(np.asarray(instance.cost_matrix()) * SCALE).astype(np.int64)


def _integer_budget(budget: float) -> int:
    return math.floor(budget * SCALE)


def _optional_nodes(instance: Instance) -> list[int]:
    """Nodes a vehicle may visit: neither the source nor a start, with a positive score."""
    fixed = {instance.source, *instance.starts}
    return [v for v in range(instance.n) if v not in fixed and instance.scores[v] > 0]


def _prizes(instance: Instance, nodes: list[int]) -> np.ndarray:
    """Prizes proportional to the scores, the smallest above the whole fleet's distance."""
    floor_ = sum(_integer_budget(b) for b in instance.budgets) + 1
    scores = instance.scores[nodes]
    smallest = float(scores.min()) if len(nodes) else 1.0
    return np.ceil(scores / smallest * floor_).astype(np.int64)


def _idle(instance: Instance) -> list[list[int]]:
    return [[start, instance.source] for start in instance.starts]


#: What both baselines support: start nodes, scores, a time limit (1 s by default) and
#: asymmetric (wind) times; one cost matrix for the whole fleet, so one airspeed.
_BASELINE: dict[str, Any] = {
    "starts": True,
    "scores": True,
    "time_limit": True,
    "default_time_limit": 1.0,
    "mixed_speeds": False,
}


@register(
    "pyvrp",
    "PyVRP (hybrid genetic search) on the prize-collecting model (baseline; optional)",
    **_BASELINE,
)
def pyvrp_planner(
    instance: Instance, *, rng: np.random.Generator, time_limit: float | None, **_: Any
) -> Output:
    """Solve with PyVRP: one vehicle type per UAV, ``max_distance`` from its budget."""
    pyvrp = _require("pyvrp", "pyvrp")
    stop = _require("pyvrp.stop", "pyvrp")
    nodes = _optional_nodes(instance)
    if not nodes:
        return Output(_idle(instance), {"status": "nothing to visit"})
    depot_nodes = sorted({instance.source, *instance.starts})
    depot_of = {v: i for i, v in enumerate(depot_nodes)}
    order = depot_nodes + nodes  # PyVRP wants the depots' locations first
    costs = _integer_costs(instance)[np.ix_(order, order)]
    prizes = _prizes(instance, nodes)
    locations = [pyvrp.Location(*map(float, instance.coords[v])) for v in order]
    depots = [pyvrp.Depot(location=i) for i in range(len(depot_nodes))]
    clients = [
        pyvrp.Client(location=len(depot_nodes) + i, prize=int(p), required=False)
        for i, p in enumerate(prizes)
    ]
    vehicles = [
        pyvrp.VehicleType(
            num_available=1,
            start_depot=depot_of[start],
            end_depot=depot_of[instance.source],
            max_distance=_integer_budget(budget),
        )
        for start, budget in zip(instance.starts, instance.budgets, strict=True)
    ]
    data = pyvrp.ProblemData(locations, clients, depots, vehicles, [costs], [np.zeros_like(costs)])
    seed = int(rng.integers(0, 2**31 - 1))
    result = pyvrp.solve(data, stop=stop.MaxRuntime(time_limit or 1.0), seed=seed, display=False)
    if not result.is_feasible():
        return Output(_idle(instance), {"status": "no feasible solution found"})
    tours = _idle(instance)
    for route in result.best.routes():
        k = route.vehicle_type()
        visits = [a.idx for a in route if a.is_client()]
        tours[k] = [instance.starts[k], *(nodes[c] for c in visits), instance.source]
    return Output(tours, {"status": "feasible", "iterations": int(result.num_iterations)})


@register(
    "ortools",
    "OR-Tools routing (guided local search) with per-node drop penalties (baseline; optional)",
    **_BASELINE,
)
def ortools_planner(
    instance: Instance, *, rng: np.random.Generator, time_limit: float | None, **_: Any
) -> Output:
    """Solve with OR-Tools: a per-vehicle distance dimension and one disjunction per node."""
    cp = _require("ortools.constraint_solver.pywrapcp", "ortools")
    enums = _require("ortools.constraint_solver.routing_enums_pb2", "ortools")
    nodes = _optional_nodes(instance)
    if not nodes:
        return Output(_idle(instance), {"status": "nothing to visit"})
    k = instance.n_uavs
    manager = cp.RoutingIndexManager(instance.n, k, list(instance.starts), [instance.source] * k)
    routing = cp.RoutingModel(manager)
    costs = _integer_costs(instance)
    transit = routing.RegisterTransitMatrix(costs.tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    routing.AddDimensionWithVehicleCapacity(
        transit, 0, [_integer_budget(b) for b in instance.budgets], True, "time"
    )
    penalty = dict(zip(nodes, _prizes(instance, nodes).tolist(), strict=True))
    for v in set(range(instance.n)) - {instance.source, *instance.starts}:
        routing.AddDisjunction([manager.NodeToIndex(v)], int(penalty.get(v, 0)))
    params = cp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = enums.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = enums.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.time_limit.FromMilliseconds(max(1, int((time_limit or 1.0) * 1000)))
    solution = routing.SolveWithParameters(params)
    if solution is None:
        return Output(_idle(instance), {"status": "no solution found"})
    tours = []
    for vehicle in range(k):
        index = routing.Start(vehicle)
        tour = []
        while not routing.IsEnd(index):
            tour.append(manager.IndexToNode(index))
            index = solution.Value(routing.NextVar(index))
        tour.append(manager.IndexToNode(index))
        tours.append(tour)
    return Output(tours, {"status": "feasible"})
