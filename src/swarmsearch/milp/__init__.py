"""Exact mixed-integer models of the paper (P1, P2, P3), solved with HiGHS.

The planners ``p1``, ``p2`` and ``p3`` (:mod:`swarmsearch.milp.planners`) are declared
in the planner registry, which imports them on first use; the models themselves are in
:mod:`swarmsearch.milp.models`.
"""

from swarmsearch.milp.models import MODELS, MilpResult, build, decode_walk, solve

__all__ = ["MODELS", "MilpResult", "build", "decode_walk", "solve"]
