"""Instance generators reproducing the paper's networks.

Both put the source at the bottom-left corner point ``(0, 0)`` and draw each UAV's
budget from ``U[budget_min, budget_max]`` minutes with the given seed.
"""

from __future__ import annotations

import numpy as np

from swarmsearch.errors import InvalidInstanceError
from swarmsearch.instance import Instance

Seed = int | np.random.Generator | None


def draw_budgets(
    n_uavs: int, budget_min: float, budget_max: float, rng: Seed = None
) -> list[float]:
    """Budgets in seconds drawn from ``U[budget_min, budget_max]`` minutes."""
    if n_uavs < 1:
        raise InvalidInstanceError(f"uavs: at least one UAV is needed, got {n_uavs}")
    if not 0 <= budget_min <= budget_max:
        raise InvalidInstanceError(
            f"budget range: need 0 <= budget-min <= budget-max, got [{budget_min}, {budget_max}]"
        )
    gen = np.random.default_rng(rng)
    return (gen.uniform(budget_min, budget_max, size=n_uavs) * 60.0).tolist()


def grid(
    rows: int = 20,
    cols: int = 30,
    width: float = 2000.0,
    height: float = 3000.0,
    *,
    n_uavs: int = 4,
    budget_min: float = 20.0,
    budget_max: float = 30.0,
    speed: float = 10.0,
    rng: Seed = None,
) -> Instance:
    """A ``rows x cols`` grid spread evenly over a ``width x height`` rectangle.

    Node ``(r, c)`` sits at ``(r * width / rows, c * height / cols)``, the centre-less
    corner of its cell, so the paper's 20 x 30 grid over 2000 m x 3000 m is 100 m apart
    in both directions; node 0 at ``(0, 0)`` is the source.

    Examples
    --------
    >>> inst = grid(20, 20, 2000, 2000, rng=1)
    >>> inst.n, inst.travel_time(0, 1)
    (400, 10.0)
    """
    if rows < 1 or cols < 1:
        raise InvalidInstanceError(f"grid: rows and cols must be >= 1, got {rows} x {cols}")
    if width <= 0 or height <= 0:
        raise InvalidInstanceError(
            f"grid: width and height must be positive, got {width} x {height}"
        )
    gen = np.random.default_rng(rng)
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    coords = np.column_stack([r.ravel() * (width / rows), c.ravel() * (height / cols)])
    return Instance(
        coords=coords,
        source=0,
        speed=speed,
        budgets=draw_budgets(n_uavs, budget_min, budget_max, gen),
        name=f"grid-{rows}x{cols}",
        meta={"generator": "grid", "rows": rows, "cols": cols, "width": width, "height": height},
    )


def random(
    nodes: int = 600,
    width: float = 2000.0,
    height: float = 3000.0,
    *,
    n_uavs: int = 4,
    budget_min: float = 20.0,
    budget_max: float = 30.0,
    speed: float = 10.0,
    rng: Seed = None,
) -> Instance:
    """``nodes`` nodes in a ``width x height`` rectangle: the source at ``(0, 0)``
    (node 0) and ``nodes - 1`` drawn uniformly.

    The network and the budgets come from the same generator, network first.
    """
    if nodes < 1:
        raise InvalidInstanceError(f"random: need at least 1 node, got {nodes}")
    if width <= 0 or height <= 0:
        raise InvalidInstanceError(
            f"random: width and height must be positive, got {width} x {height}"
        )
    gen = np.random.default_rng(rng)
    pts = gen.uniform((0.0, 0.0), (width, height), size=(nodes - 1, 2))
    coords = np.vstack([[0.0, 0.0], pts])
    return Instance(
        coords=coords,
        source=0,
        speed=speed,
        budgets=draw_budgets(n_uavs, budget_min, budget_max, gen),
        name=f"random-{nodes}",
        meta={"generator": "random", "nodes": nodes, "width": width, "height": height},
    )
