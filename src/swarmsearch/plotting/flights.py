"""Figures of the flight test (paper Fig. 9): waypoints visited and battery used over time.

Each panel draws, per planner (one colour), the flown curves (solid, one per flight)
beside the planned curve (dashed, from the instance's flight model).
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from swarmsearch.experiments.flights import Flight


def _axes(ax: Axes | None) -> Axes:
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.2))
    return ax


def _planners(flights: Sequence[Flight]) -> list[str]:
    return list(dict.fromkeys(f.planner for f in flights))


def plot_waypoints_visited(flights: Sequence[Flight], ax: Axes | None = None) -> Axes:
    """Waypoints visited by the whole fleet over time, flown and planned (Fig. 9a)."""
    import matplotlib.pyplot as plt

    from swarmsearch.experiments.flights import planned_curves

    ax = _axes(ax)
    cmap = plt.get_cmap("tab10")
    for i, name in enumerate(_planners(flights)):
        mine = [f for f in flights if f.planner == name]
        for j, f in enumerate(mine):
            label = f"{name} flown" if j == 0 else None
            ax.step(f.times, f.visited.sum(axis=1), where="post", color=cmap(i), lw=1.2,
                    alpha=0.6, label=label)  # fmt: skip
        longest = max(mine, key=lambda f: f.times[-1])
        visited, _ = planned_curves(longest.plan, longest.times)
        ax.step(longest.times, visited.sum(axis=1), where="post", color=cmap(i), ls="--",
                lw=1.8, label=f"{name} planned")  # fmt: skip
    ax.set_xlabel("time (s)")
    ax.set_ylabel("waypoints visited")
    ax.set_title("waypoints visited over time")
    ax.grid(alpha=0.3)
    ax.legend()
    return ax


def plot_battery_used(flights: Sequence[Flight], ax: Axes | None = None) -> Axes:
    """Battery used per UAV over time, flown and planned (Fig. 9b)."""
    import matplotlib.pyplot as plt

    from swarmsearch.experiments.flights import planned_curves

    ax = _axes(ax)
    cmap = plt.get_cmap("tab10")
    styles = ("-", "-.", ":", (0, (5, 1)))
    for i, name in enumerate(_planners(flights)):
        mine = [f for f in flights if f.planner == name]
        uavs = mine[0].battery_used.shape[1]
        for k in range(uavs):
            for j, f in enumerate(mine):
                label = f"{name} UAV {k + 1} flown" if j == 0 else None
                ax.plot(f.times, 100 * f.battery_used[:, k], color=cmap(i), alpha=0.5, lw=1.0,
                        ls=styles[k % len(styles)], label=label)  # fmt: skip
        longest = max(mine, key=lambda f: f.times[-1])
        _, used = planned_curves(longest.plan, longest.times)
        for k in range(uavs):
            ax.plot(longest.times, 100 * used[:, k], color=cmap(i), ls="--", lw=1.8,
                    label=f"{name} UAV {k + 1} planned" if k == 0 else None)  # fmt: skip
    ax.set_xlabel("time (s)")
    ax.set_ylabel("battery used (%)")
    ax.set_title("battery used over time")
    ax.set_ylim(0, max(100.0, ax.get_ylim()[1]))
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    return ax


def figure_bytes(flights: Sequence[Flight]) -> dict[str, bytes]:
    """``fig9a-waypoints.png`` and ``fig9b-battery.png`` in memory."""
    import matplotlib.pyplot as plt

    out = {}
    for name, draw in (
        ("fig9a-waypoints.png", plot_waypoints_visited),
        ("fig9b-battery.png", plot_battery_used),
    ):
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        draw(flights, ax)
        buffer = io.BytesIO()
        fig.tight_layout()
        fig.savefig(buffer, format="png", dpi=110)
        plt.close(fig)
        out[name] = buffer.getvalue()
    return out


__all__ = ["figure_bytes", "plot_battery_used", "plot_waypoints_visited"]
