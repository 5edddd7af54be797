"""The ``swarmsearch experiment ...`` commands.

Each experiment module provides ``add_parser(group)``, adding its own subcommand
to the ``experiment`` group and setting ``func`` on it.
"""

from __future__ import annotations

import argparse
import importlib

_MODULES = (
    "swarmsearch.experiments.flights_cli",
    "swarmsearch.experiments.optimality",
    "swarmsearch.experiments.paper",
    "swarmsearch.experiments.top",
)


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add the ``experiment`` command and its subcommands."""
    exp = sub.add_parser("experiment", help="run an experiment (see: experiment -h)")
    group = exp.add_subparsers(dest="experiment", required=True, metavar="EXPERIMENT")
    for name in _MODULES:
        importlib.import_module(name).add_parser(group)
