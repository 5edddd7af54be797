"""The planner registry and the one front door, :func:`plan`.

Each planner registers a :class:`PlannerSpec` saying what it supports; :func:`plan`
checks the request against it, applies the battery reserve, times the run and wraps
the tours in a :class:`~swarmsearch.plan.Plan` whose figures are computed from the
instance. The CLI, the experiments and the C2 server all come through here.

The registry is lazy: the built-in planners are declared here by name, with the module
whose import registers them (:data:`BUILTIN`), and a module is imported the first time
one of its planners is asked for. Listing the names (:func:`planner_names`) imports
nothing, so ``swarmsearch --help`` does not load numba, rustworkx or HiGHS, and the
registry needs no import of the planners (nor of :mod:`swarmsearch.milp`): no cycle.
"""

from __future__ import annotations

import dataclasses
import importlib
import logging
import os
import time
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

from swarmsearch.errors import InfeasibleError, TooLargeError, UnsupportedError

if TYPE_CHECKING:
    import numpy as np

    from swarmsearch.instance import Instance
    from swarmsearch.plan import Plan

    Seed = int | np.random.Generator | None

# numpy and the plan are imported in plan(): listing the planners (the CLI's parser)
# needs neither.

logger = logging.getLogger("swarmsearch")


class Output(NamedTuple):
    """What a planner function returns: the tours, and what it says about itself."""

    tours: list[list[int]]
    info: dict[str, Any] | None = None


class PlannerFunc(Protocol):
    def __call__(
        self,
        instance: Instance,
        *,
        rng: np.random.Generator,
        time_limit: float | None,
        **options: Any,
    ) -> Output: ...


@dataclasses.dataclass(frozen=True)
class PlannerSpec:
    """A registered planner and what it can do.

    Attributes
    ----------
    name
        Registry name (``gb``, ``cv-opt``, ...).
    func
        The planner function.
    summary
        One line for ``--help`` and listings.
    starts
        Handles UAV start nodes other than the source.
    scores
        Maximises score; otherwise it treats every node alike (still feasible).
    time_limit
        Takes a time limit (anytime or exact with a limit); ``default_time_limit``
        is used when none is given.
    exact
        Proves optimality (within its time limit).
    max_nodes
        Largest instance it accepts, or ``None``.
    options
        Names of the extra keyword options it accepts.
    asymmetric
        Handles flight times that differ by direction (wind).
    mixed_speeds
        Handles UAVs with different airspeeds (one cost matrix per UAV).
    """

    name: str
    func: PlannerFunc
    summary: str
    starts: bool = True
    scores: bool = False
    time_limit: bool = False
    default_time_limit: float | None = None
    exact: bool = False
    max_nodes: int | None = None
    options: tuple[str, ...] = ()
    asymmetric: bool = True
    mixed_speeds: bool = True


#: The built-in planners, in listing order: name -> module whose import registers it.
BUILTIN: Mapping[str, str] = {
    "cv-opt": "swarmsearch.planners.christofides",
    "cv-ax": "swarmsearch.planners.christofides",
    "gb": "swarmsearch.planners.greedy",
    "dp": "swarmsearch.planners.greedy",
    "swarm": "swarmsearch.planners.swarm",
    "pyvrp": "swarmsearch.planners.baselines",
    "ortools": "swarmsearch.planners.baselines",
    "p1": "swarmsearch.milp.planners",
    "p2": "swarmsearch.milp.planners",
    "p3": "swarmsearch.milp.planners",
}

_REGISTRY: dict[str, PlannerSpec] = {}


def register(name: str, summary: str, **capabilities: Any) -> Callable[[PlannerFunc], PlannerFunc]:
    """Decorator adding a planner function to the registry."""

    def deco(func: PlannerFunc) -> PlannerFunc:
        if name in _REGISTRY:
            raise ValueError(f"planner {name!r} registered twice")
        _REGISTRY[name] = PlannerSpec(name=name, func=func, summary=summary, **capabilities)
        return func

    return deco


def planner_names() -> list[str]:
    """Every planner's name: the built-in ones in :data:`BUILTIN` order, then the others
    in registration order. Imports no planner."""
    return list(BUILTIN) + [name for name in _REGISTRY if name not in BUILTIN]


def _load(name: str) -> None:
    """Import the module that registers the built-in planner ``name``, if not done yet."""
    if name in _REGISTRY or name not in BUILTIN:
        return
    importlib.import_module(BUILTIN[name])
    if name not in _REGISTRY:  # a declaration that its module does not keep: our bug
        raise RuntimeError(f"{BUILTIN[name]} does not register the planner {name!r}")


def available_planners() -> Mapping[str, PlannerSpec]:
    """All planners by name, in :func:`planner_names` order (imports every planner).

    Examples
    --------
    >>> names = list(available_planners())
    >>> names[:4]
    ['cv-opt', 'cv-ax', 'gb', 'dp']
    >>> available_planners()["p3"].exact
    True
    """
    for name in BUILTIN:
        _load(name)
    return {name: _REGISTRY[name] for name in planner_names()}


def get_planner(method: str) -> PlannerSpec:
    """The spec of a planner (importing its module), or a clear error listing the names."""
    _load(method)
    try:
        return _REGISTRY[method]
    except KeyError:
        raise UnsupportedError(
            f"unknown algorithm {method!r} (choose from: {', '.join(planner_names())})"
        ) from None


def cpus() -> int:
    """The CPUs this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def threads_option(method: str, processes: int = 1) -> dict[str, int]:
    """``{"workers": 1}`` where ``processes`` planning at once leave fewer than two CPUs to
    each and the planner has a ``workers`` option (its threads), else ``{}``: its default.

    For callers that plan in several processes at once (an experiment on Dask, the C2's
    planning workers), so that they do not oversubscribe the cores (``swarm``'s default
    is the CPUs, at most 2).
    """
    if "workers" not in get_planner(method).options or cpus() // max(1, processes) >= 2:
        return {}
    return {"workers": 1}


def _fitting(n: int, exclude: str) -> list[str]:
    """The heuristics (of gb, dp, swarm) that take ``n`` nodes, for an error's hint."""
    out = []
    for name in ("gb", "dp", "swarm"):
        limit = get_planner(name).max_nodes if name != exclude else 0
        if limit is None or limit >= n:
            out.append(name)
    return out or ["gb"]


def plan(
    instance: Instance,
    method: str = "gb",
    *,
    rng: Seed = 0,
    time_limit: float | None = None,
    reserve: float = 0.0,
    **options: Any,
) -> Plan:
    """Plan one tour per UAV with a registered planner.

    Parameters
    ----------
    instance
        The problem.
    method
        A registry name, see :func:`available_planners`.
    rng
        Seed or generator for planners that use randomness.
    time_limit
        Seconds, for planners that take a limit.
    reserve
        Fraction of each budget kept back for safety (0 <= reserve < 1): the planner
        sees budgets ``B(k) * (1 - reserve)``; the plan is checked against the full ones.
    **options
        Planner-specific options (see the planner's ``options``).

    Returns
    -------
    Plan
        The tours with figures computed from ``instance``.

    Examples
    --------
    >>> from swarmsearch import generators
    >>> p = plan(generators.grid(10, 10, 1000, 1000, rng=0), "gb")
    >>> p.is_feasible()
    True
    """
    import numpy as np

    from swarmsearch.plan import Plan

    spec = get_planner(method)
    if not 0.0 <= reserve < 1.0:
        raise UnsupportedError(f"reserve: must be in [0, 1), got {reserve}")
    unknown = sorted(set(options) - set(spec.options))
    if unknown:
        raise UnsupportedError(
            f"{spec.name} has no option {unknown[0]!r}"
            + (f" (options: {', '.join(spec.options)})" if spec.options else "")
        )
    if time_limit is not None:
        if not spec.time_limit:
            raise UnsupportedError(f"{spec.name} does not take a time limit")
        if not time_limit > 0:
            raise UnsupportedError(f"time limit: must be positive, got {time_limit}")
    elif spec.time_limit:
        time_limit = spec.default_time_limit
    if spec.max_nodes is not None and instance.n > spec.max_nodes:
        hint = " — use a heuristic: " + " or ".join(_fitting(instance.n, exclude=spec.name))
        raise TooLargeError(
            f"{spec.name} is limited to {spec.max_nodes} nodes, the instance has {instance.n}{hint}"
        )
    if not spec.starts and any(s != instance.source for s in instance.starts):
        raise UnsupportedError(f"{spec.name} needs every UAV to start at the source")
    if not spec.scores and np.ptp(instance.scores) > 0:
        logger.warning("%s ignores node scores: it treats every node alike", spec.name)
    _check_flight_model(spec, instance)

    working = planning_instance(instance, reserve)
    # A UAV on the ground whose budget cannot pay for take-off and landing stays home:
    # it is left out of the planner's instance (a budget of 0 would still let it "fly"
    # arcs of zero cost) and gets the idle tour [s, s].
    grounded = [
        k
        for k, (start, b) in enumerate(zip(instance.starts, instance.budgets))
        if start == instance.source
        and b * (1.0 - reserve) < instance.takeoff_time[k] + instance.landing_time[k]
    ]
    flying = [k for k in range(instance.n_uavs) if k not in grounded]
    if grounded and flying:
        working = _subfleet(working, flying)
    for k, start in enumerate(working.starts):
        home = working.travel_time(start, working.source, k)
        if not working.within_budget(home, k):
            raise InfeasibleError(
                f"UAV {flying[k] + 1} cannot fly home: {home:.1f} s from its start node {start} "
                f"to the source, {working.budgets[k]:.1f} s of budget left after take-off, landing "
                "and reserve"
            )

    generator = np.random.default_rng(rng)
    began = time.perf_counter()
    if flying:
        out = spec.func(working, rng=generator, time_limit=time_limit, **options)
    else:
        out = Output([])
    tours = [list(t) for t in out.tours]
    if grounded:
        planned = iter(tours)
        tours = [
            [instance.source, instance.source] if k in grounded else next(planned)
            for k in range(instance.n_uavs)
        ]
    runtime = time.perf_counter() - began
    info = dict(out.info or {})
    if grounded:
        info["grounded"] = [k + 1 for k in grounded]
    if reserve > 0:
        info["reserve"] = reserve
    result = Plan(instance=instance, tours=tours, algorithm=spec.name, runtime=runtime, info=info)
    if not result.is_feasible():
        logger.warning("%s returned an infeasible plan: %s", spec.name, result.violations())
    return result


def _check_flight_model(spec: PlannerSpec, instance: Instance) -> None:
    """Refuse, naming the planners that can, what the planner's model cannot express."""
    needs = []
    if not instance.symmetric and not spec.asymmetric:
        needs.append(
            ("asymmetric", "flight times that differ by direction (wind, or climbs over terrain)")
        )
    if len(set(instance.speeds)) > 1 and not spec.mixed_speeds:
        needs.append(("mixed_speeds", "UAVs with different speeds"))
    if not needs:
        return
    field, what = needs[0]
    able = [name for name, other in available_planners().items() if getattr(other, field)]
    raise UnsupportedError(f"{spec.name} cannot plan {what}; planners that can: {', '.join(able)}")


def _subfleet(instance: Instance, uavs: list[int]) -> Instance:
    """The instance with only the UAVs ``uavs`` (in that order)."""
    return instance.replace(
        budgets=[instance.budgets[k] for k in uavs],
        starts=[instance.starts[k] for k in uavs],
        speeds=[instance.speeds[k] for k in uavs],
        takeoff_time=[instance.takeoff_time[k] for k in uavs],
        landing_time=[instance.landing_time[k] for k in uavs],
    )


def planning_instance(instance: Instance, reserve: float = 0.0) -> Instance:
    """The instance a planner sees: budgets less the reserve, take-off and landing.

    Take-off and landing are fixed costs of every UAV that flies, so the planner gets
    ``B(k) (1 - reserve) - takeoff(k) - landing(k)`` (at least 0) and an instance
    without them; its arc costs (:meth:`Instance.cost_matrix`) keep the waypoint
    overhead. A tour within these budgets is within the real ones.
    """
    if reserve == 0 and not any(instance.takeoff_time) and not any(instance.landing_time):
        return instance
    budgets = [
        max(0.0, b * (1.0 - reserve) - up - down)
        for b, up, down in zip(instance.budgets, instance.takeoff_time, instance.landing_time)
    ]
    return instance.replace(budgets=budgets, takeoff_time=0.0, landing_time=0.0)
