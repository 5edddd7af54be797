"""Tours on the field, one colour per UAV, like the paper's Figs. 3-5."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from swarmsearch.airspace import flown_path
from swarmsearch.plan import Plan

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


def plot_plan(plan: Plan, ax: Axes | None = None, *, title: str | None = None) -> Axes:
    """Draw the nodes, the source and each UAV's tour in its own colour.

    Parameters
    ----------
    plan
        The plan to draw (its instance gives the coordinates).
    ax
        Axes to draw on; a new figure is made when ``None``.
    title
        Title; by default the algorithm, coverage and fleet size.

    Returns
    -------
    matplotlib.axes.Axes
    """
    import matplotlib.pyplot as plt

    inst = plan.instance
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 7))
    xy = inst.coords
    visited = np.zeros(inst.n, dtype=bool)
    visited[plan.visited] = True
    small = max(1.0, min(12.0, 4000.0 / inst.n))
    ax.scatter(
        xy[~visited, 0],
        xy[~visited, 1],
        s=small,
        c="0.75",
        marker="x",
        linewidths=0.8,
        label="not visited",
        zorder=1,
    )
    if inst.airspace is not None:
        for i, zone in enumerate(inst.airspace.zones):
            ring = np.asarray(zone.exterior.coords)
            label = f"no-fly zone + {inst.airspace.margin:g} m" if i == 0 else None
            ax.fill(ring[:, 0], ring[:, 1], color="tab:red", alpha=0.2, lw=0, label=label)
    colours = plt.get_cmap("tab10" if len(plan.tours) <= 10 else "tab20")
    for k, tour in enumerate(plan.tours):
        pts = xy[list(tour)]
        # the flown track: routed legs go round the no-fly zones through via-points
        track, _ = flown_path(inst, pts)
        colour = colours(k % colours.N)
        minutes = f"{plan.tour_times[k] / 60:.1f}/{inst.budgets[k] / 60:.1f} min"
        label = f"UAV {k + 1}: {len(set(tour))} nodes, {minutes}"
        ax.plot(track[:, 0], track[:, 1], "-", color=colour, lw=1.2, label=label, zorder=2)
        ax.scatter(pts[:, 0], pts[:, 1], s=small, color=colour, zorder=3)
    src = xy[inst.source]
    ax.scatter([src[0]], [src[1]], s=140, marker="*", c="black", label="source s", zorder=4)
    starts = {s for s in inst.starts if s != inst.source}
    if starts:
        idx = sorted(starts)
        ax.scatter(xy[idx, 0], xy[idx, 1], s=80, marker="^", c="black", label="start", zorder=4)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title is None:
        title = f"{plan.algorithm or 'plan'}: coverage {plan.coverage:.1%}, {len(plan.tours)} UAVs"
    ax.set_title(title)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    return ax


def save_plan_figure(plan: Plan, path: str, *, title: str | None = None) -> None:
    """Plot a plan and save it (PNG or SVG, by the file's suffix)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 7))
    try:
        plot_plan(plan, ax, title=title)
        fig.tight_layout()
        save_figure_atomic(fig, path, dpi=120)
    finally:
        plt.close(fig)


def save_figure_atomic(fig: Figure, path: str | Path, *, dpi: int) -> None:
    """Save ``fig`` (format from the suffix) to a temporary file and rename it into place.

    An existing file is replaced only by a complete one; a failure leaves no partial file.
    The folder is created if needed, as for the JSON outputs.
    """
    from swarmsearch.atomic import write_atomic

    path = Path(path)
    fmt = path.suffix.lstrip(".").lower()
    write_atomic(path, lambda f: fig.savefig(f, format=fmt, dpi=dpi), binary=True)
