"""Exact mixed-integer models of the paper (P1, P2, P3), solved with HiGHS.

Importing this package registers the planners ``p1``, ``p2`` and ``p3``; the models
themselves are in :mod:`swarmsearch.milp.models`.
"""

from swarmsearch.milp import planners  # noqa: F401  (registers p1, p2, p3)
from swarmsearch.milp.models import MODELS, MilpResult, build, decode_walk, solve

__all__ = ["MODELS", "MilpResult", "build", "decode_walk", "solve"]
