"""Planner options from the command line: ``--objective`` and ``--option KEY=VALUE``.

Checked against the planner's registered options before anything runs; values are JSON
scalars (a number, ``true``/``false``, ``null``), anything else is taken as text.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence

from swarmsearch.errors import SwarmSearchError

#: Planner options that only the library can set (they take a Python object).
_API_ONLY_OPTIONS = ("progress",)

#: The built-in planners' settable options, for ``--help`` without importing the planners
#: (numba, HiGHS...); ``tests/test_cli.py`` checks it against the registered specs.
DECLARED_OPTIONS = {
    "swarm": ("objective", "iterations", "fallback", "workers"),
    "p1": ("mip_rel_gap", "strengthen"),
    "p2": ("mip_rel_gap", "every_uav_flies"),
    "p3": ("mip_rel_gap", "every_uav_flies"),
}


def _option_value(key: str, text: str) -> object:
    """A ``--option`` value: a JSON scalar (number, true/false, null), else the text."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        return text
    if isinstance(value, (list, dict)):
        raise SwarmSearchError(f"--option {key}: must be a single value, got {text!r}")
    if isinstance(value, float) and not (math.isfinite(value) and abs(value) <= 1e12):
        raise SwarmSearchError(f"--option {key}: must be a finite number, got {text!r}")
    return value


def planner_options(algorithm: str, objective: str | None, items: Sequence[str]) -> dict:
    """``--objective`` and ``--option KEY=VALUE`` checked against the planner's options."""
    from swarmsearch.planners.registry import get_planner

    spec = get_planner(algorithm)
    options: dict[str, object] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or not key:
            raise SwarmSearchError(f"--option {item!r}: must be KEY=VALUE")
        options[key] = _option_value(key, text.strip())
    if objective is not None:
        options["objective"] = objective
    for key in options:
        if key not in spec.options or key in _API_ONLY_OPTIONS:
            settable = [o for o in spec.options if o not in _API_ONLY_OPTIONS]
            flag = "--objective" if key == "objective" else f"--option {key}"
            raise SwarmSearchError(
                f"{flag}: {algorithm} has no such option"
                + (f" (its options: {', '.join(settable)})" if settable else " (it has none)")
            )
    return options


def options_help() -> str:
    """The settable options of every planner that has some, for ``--help``."""
    return "; ".join(f"{name}: {', '.join(keys)}" for name, keys in DECLARED_OPTIONS.items())
