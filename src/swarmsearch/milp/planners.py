"""The exact models P1, P2 and P3 as registered planners ``p1``, ``p2`` and ``p3``."""

from __future__ import annotations

from typing import Any

import numpy as np

from swarmsearch.errors import InfeasibleError, SwarmSearchError
from swarmsearch.instance import Instance
from swarmsearch.milp.models import DEFAULT_REL_GAP, solve
from swarmsearch.planners.registry import Output, register

_EXACT: dict[str, Any] = {"exact": True, "time_limit": True, "default_time_limit": 60.0}

_WHAT = {
    "p1": "cover every node in minimum total flight time",
    "p2": "cover every node in minimum total flight time",
    "p3": "visit the most score within the budgets",
}


def _run(
    instance: Instance,
    kind: str,
    rng: np.random.Generator,
    time_limit: float | None,
    **options: Any,
) -> Output:
    result = solve(
        instance,
        kind,
        time_limit=time_limit,
        mip_rel_gap=options.get("mip_rel_gap", DEFAULT_REL_GAP),
        every_uav_flies=bool(options.get("every_uav_flies", False)),
        strengthen=bool(options.get("strengthen", True)),
        seed=int(rng.integers(0, 2**31 - 1)),
    )
    if result.status == "infeasible":
        raise InfeasibleError(f"{kind.upper()} is infeasible: the UAVs cannot {_WHAT[kind]}")
    if result.tours is None:
        limit = f" of {time_limit:g} s" if time_limit is not None else ""
        raise SwarmSearchError(
            f"{kind.upper()}: no solution within the time limit{limit} ({result.message})"
        )
    return Output(result.tours, result.info())


@register(
    "p1",
    "exact P1 (MIP, MTZ): cover every node in minimum total flight time",
    max_nodes=30,
    options=("mip_rel_gap", "strengthen"),
    **_EXACT,
)
def p1(
    instance: Instance, *, rng: np.random.Generator, time_limit: float | None, **options: Any
) -> Output:
    """P1: minimum total flight time covering every node, subtours cut by MTZ."""
    return _run(instance, "p1", rng, time_limit, **options)


@register(
    "p2",
    "exact P2 (MIP, lazy ASEC): cover every node in minimum total flight time, revisits allowed",
    max_nodes=30,
    options=("mip_rel_gap", "every_uav_flies"),
    **_EXACT,
)
def p2(
    instance: Instance, *, rng: np.random.Generator, time_limit: float | None, **options: Any
) -> Output:
    """P2: as P1 with the alternative subtour elimination constraints (added lazily)."""
    return _run(instance, "p2", rng, time_limit, **options)


@register(
    "p3",
    "exact P3 (MIP, lazy ASEC): visit the most nodes (score) within the budgets",
    max_nodes=40,
    scores=True,
    options=("mip_rel_gap", "every_uav_flies"),
    **_EXACT,
)
def p3(
    instance: Instance, *, rng: np.random.Generator, time_limit: float | None, **options: Any
) -> Output:
    """P3: maximum total score of the visited nodes within the budgets."""
    return _run(instance, "p3", rng, time_limit, **options)
