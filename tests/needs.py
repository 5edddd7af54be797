"""What a test needs from the machine: skip without it, but fail under CI.

On a developer's machine a missing browser or a MAVSDK build that cannot load is a
reason to skip (said clearly). Under ``CI=true`` (set by ``.ci/run`` and by most CI
services) the same setup failure fails the run, so CI cannot go green with the
vehicle and browser tests not run.
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType
from typing import NoReturn

import pytest

#: Whether setup failures fail instead of skipping.
CI = os.environ.get("CI", "").strip().lower() in ("true", "1", "yes")


def unavailable(reason: str, *, module: bool = False) -> NoReturn:
    """Skip with ``reason`` (``module``: the whole test module), or fail under CI."""
    if CI:
        pytest.fail(f"{reason} (CI=true: a setup failure fails, it does not skip)", pytrace=False)
    pytest.skip(reason, allow_module_level=module)


def need_module(name: str, why: str = "") -> ModuleType:
    """Import ``name`` for a whole test module, or :func:`unavailable` saying why not.

    Any exception counts, not only ``ImportError``: a native library that cannot load
    (MAVSDK's) raises ``OSError`` and the like.
    """
    try:
        return importlib.import_module(name)
    except Exception as err:
        hint = f" ({why})" if why else ""
        unavailable(f"{name} cannot be imported{hint}: {err}", module=True)
