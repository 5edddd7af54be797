"""swarmsearch: plan and fly coordinated drone-swarm searches.

>>> import swarmsearch
>>> inst = swarmsearch.generators.grid(10, 10, 1000, 1000, n_uavs=2, rng=0)
>>> swarmsearch.plan(inst, "dp").is_feasible()
True
>>> "gb" in swarmsearch.available_planners()
True

``swarmsearch.plan`` is the front door (:func:`swarmsearch.planners.plan`), and
``swarmsearch.planners`` the subpackage of planners and their registry.

Importing ``swarmsearch`` loads nothing but its error classes: every other name is
imported on first use (PEP 562), so the command line starts without numpy, and each
planner's module (numba, rustworkx, HiGHS, ...) is imported the first time it is used.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

from swarmsearch.errors import (
    InfeasibleError,
    InvalidInstanceError,
    InvalidPlanError,
    SwarmSearchError,
    TooLargeError,
    UnsupportedError,
)

if TYPE_CHECKING:
    from swarmsearch import errors, generators
    from swarmsearch.instance import Instance
    from swarmsearch.plan import Plan
    from swarmsearch.planners import _CallablePackage, available_planners, plan

    # the subpackage, still callable as the deprecated ``swarmsearch.available_planners()`` (which
    # the C2 server calls until it moves to ``available_planners()``)
    planners: _CallablePackage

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

#: Names imported on first use: name -> (module, attribute or None for the module itself).
_LAZY: dict[str, tuple[str, str | None]] = {
    "Instance": ("swarmsearch.instance", "Instance"),
    "Plan": ("swarmsearch.plan", "Plan"),
    "plan": ("swarmsearch.planners.registry", "plan"),
    "available_planners": ("swarmsearch.planners.registry", "available_planners"),
    "generators": ("swarmsearch.generators", None),
    "planners": ("swarmsearch.planners", None),
    "errors": ("swarmsearch.errors", None),
}


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'swarmsearch' has no attribute {name!r}")
    module, attribute = _LAZY[name]
    value = importlib.import_module(module)
    if attribute is not None:
        value = getattr(value, attribute)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)


class _Package(types.ModuleType):
    """This package, whose name ``plan`` stays the front door.

    Importing the submodule ``swarmsearch.plan`` (where :class:`Plan` lives) makes the
    import system bind it to this package's attribute ``plan``; the front door is the
    function of that name, so that one binding is refused. ``import swarmsearch.plan``
    and ``from swarmsearch.plan import Plan`` still work (``sys.modules``).
    """

    def __setattr__(self, name: str, value: Any) -> None:
        if name == "plan" and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
