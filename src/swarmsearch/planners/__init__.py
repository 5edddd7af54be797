"""Planners behind one registry and one front door, :func:`plan`.

Importing this package registers the built-in planners; ``planners()`` lists them.
"""

from swarmsearch.planners import baselines, christofides, greedy, swarm  # noqa: F401  (registers them)
from swarmsearch.planners.registry import (
    Output,
    PlannerSpec,
    get_planner,
    plan,
    planners,
    register,
)

__all__ = ["Output", "PlannerSpec", "get_planner", "plan", "planners", "register"]
