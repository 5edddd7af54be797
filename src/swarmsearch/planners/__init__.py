"""Planners behind one registry and one front door, :func:`plan`.

Importing this package registers the built-in planners, in the order ``planners()``
lists them: the paper's heuristics, our own planner, the baselines, the exact models.
"""

from swarmsearch.planners.registry import (
    Output,
    PlannerSpec,
    get_planner,
    plan,
    planners,
    register,
)

# isort: split
from swarmsearch.planners import christofides, greedy  # noqa: F401  (registers them)

# isort: split
from swarmsearch.planners import swarm  # noqa: F401

# isort: split
from swarmsearch.planners import baselines  # noqa: F401

# isort: split
from swarmsearch import milp  # noqa: F401

__all__ = ["Output", "PlannerSpec", "get_planner", "plan", "planners", "register"]
