"""swarmsearch: plan and fly coordinated drone-swarm searches.

>>> import swarmsearch
>>> inst = swarmsearch.generators.grid(10, 10, 1000, 1000, n_uavs=2, rng=0)
>>> swarmsearch.plan(inst, "dp").is_feasible()
True
>>> "gb" in swarmsearch.available_planners()
True

``swarmsearch.plan`` is the front door (:func:`swarmsearch.planners.plan`), and
``swarmsearch.planners`` the subpackage of planners and their registry. Importing
``swarmsearch`` loads numpy and no planner: each planner's module (numba, rustworkx,
HiGHS, ...) is imported the first time it is used.
"""

from typing import TYPE_CHECKING

from swarmsearch import errors, generators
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

if TYPE_CHECKING:
    # the subpackage, still callable as the deprecated ``swarmsearch.planners()`` (which
    # the C2 server calls until it moves to ``available_planners()``)
    from swarmsearch.planners import _CallablePackage

    planners: _CallablePackage
else:
    from swarmsearch import planners

# isort: split
# The front door, bound after ``swarmsearch.plan`` (the module of ``Plan``) was imported,
# so that the name means the function; the module stays importable by its full name.
from swarmsearch.planners import available_planners, plan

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
    "__version__",
    "available_planners",
    "errors",
    "generators",
    "plan",
    "planners",
]
