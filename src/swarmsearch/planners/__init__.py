"""Planners behind one registry and one front door, :func:`plan`.

The registry (:mod:`swarmsearch.planners.registry`) declares the built-in planners by
name and imports a planner's module the first time it is used, so importing this package
is cheap. :func:`available_planners` lists them all, in a fixed order: the paper's
heuristics, our own planner, the baselines, the exact models.
"""

from __future__ import annotations

import sys
import types
import warnings
from collections.abc import Mapping

from swarmsearch.planners.registry import (
    BUILTIN,
    Output,
    PlannerSpec,
    available_planners,
    get_planner,
    plan,
    planner_names,
    register,
)

__all__ = [
    "BUILTIN",
    "Output",
    "PlannerSpec",
    "available_planners",
    "get_planner",
    "plan",
    "planner_names",
    "register",
]


class _CallablePackage(types.ModuleType):
    """This package, also callable as the former function ``swarmsearch.available_planners()``.

    ``swarmsearch.planners`` used to be a function that shadowed this package; callers
    written against it keep working (with a :class:`DeprecationWarning`) until they move
    to :func:`available_planners`.
    """

    def __call__(self) -> Mapping[str, PlannerSpec]:
        warnings.warn(
            "swarmsearch.available_planners() is deprecated: use swarmsearch.available_planners()",
            DeprecationWarning,
            stacklevel=2,
        )
        return available_planners()


sys.modules[__name__].__class__ = _CallablePackage
