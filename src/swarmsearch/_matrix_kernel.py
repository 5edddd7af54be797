"""A numba kernel for the dense cost matrix of straight legs in still air.

:meth:`~swarmsearch.instance.Instance.cost_matrix` uses it from
:data:`~swarmsearch.instance.FAST_MATRIX_NODES` nodes up when the instance has no wind,
airspace or terrain: the same values as :func:`swarmsearch.flight.leg_times` (the C
library's ``hypot`` of the same differences, divided by the same airspeed: equal to the
bit), computed one row at a time into the matrix, with no temporaries (10,000 nodes:
~0.5 s against 2-4 s in numpy blocks on a quiet machine, 17 s at a load of 6).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def still_air_rows(coords: np.ndarray, airspeed: float, lo: int, hi: int, out: np.ndarray) -> None:
    """Rows ``lo..hi-1`` of the leg times between all nodes: ``hypot(dx, dy) / airspeed``."""
    n = coords.shape[0]
    for i in range(lo, hi):
        xi, yi = coords[i, 0], coords[i, 1]
        for j in range(n):
            out[i - lo, j] = math.hypot(coords[j, 0] - xi, coords[j, 1] - yi) / airspeed


def warm() -> None:
    """Compile (or load from numba's cache) the kernel, for writable and for read-only
    coordinates (an :class:`~swarmsearch.instance.Instance`'s own are read-only: another
    numba type, which compiled inside the first planning call above 1,000 nodes)."""
    coords = np.zeros((2, 2))
    still_air_rows(coords, 1.0, 0, 2, np.empty((2, 2)))
    coords.flags.writeable = False
    still_air_rows(coords, 1.0, 0, 2, np.empty((2, 2)))
