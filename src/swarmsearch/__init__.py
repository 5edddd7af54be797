"""swarmsearch: plan and fly coordinated drone-swarm searches.

>>> import swarmsearch
>>> inst = swarmsearch.generators.grid(10, 10, 1000, 1000, n_uavs=2, rng=0)
>>> swarmsearch.plan(inst, "dp").is_feasible()
True
"""

from swarmsearch import generators
from swarmsearch.errors import (
    InfeasibleError,
    InvalidInstanceError,
    InvalidPlanError,
    SwarmSearchError,
    TooLargeError,
    UnsupportedError,
)
from swarmsearch.instance import Instance
from swarmsearch.plan import Plan
from swarmsearch.planners import plan, planners

__version__ = "0.1.0"

__all__ = [
    "InfeasibleError",
    "Instance",
    "InvalidInstanceError",
    "InvalidPlanError",
    "Plan",
    "SwarmSearchError",
    "TooLargeError",
    "UnsupportedError",
    "generators",
    "plan",
    "planners",
]
