"""Figures of a Monte Carlo experiment, like the paper's Figs. 6 and 7.

Each function draws one network's panel from the raw table (one row per plan, the
columns of :mod:`swarmsearch.experiments.runner`) and takes ``ax=None``;
:func:`save_experiment_figures` puts the panels of every network side by side.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: (file stem, column, y label, log scale) of the paper's Fig. 7 panels.
FIG7 = (
    ("fig7a-runtime", "runtime_s", "mean planner run time (s)", True),
    (
        "fig7b-mean-distance",
        "mean_node_distance_m",
        "mean distance of tour nodes from s (m)",
        False,
    ),
    ("fig7c-battery30", "battery30_distance_m", "distance from s at 30 % battery (m)", False),
    ("fig7d-battery25", "battery25_distance_m", "distance from s at 25 % battery (m)", False),
)


def _order(raw: pd.DataFrame, algorithms: Sequence[str] | None) -> tuple[list[str], list[int]]:
    algs = list(algorithms) if algorithms is not None else list(dict.fromkeys(raw["algorithm"]))
    fleets = sorted(int(k) for k in raw["uavs"].unique())
    return algs, fleets


def _colours(n: int) -> list[tuple[float, float, float, float]]:
    import matplotlib.pyplot as plt

    cmap = plt.get_cmap("tab10")
    return [cmap(i % 10) for i in range(n)]


def _axes(ax: Axes | None) -> Axes:
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4))
    return ax


Group = tuple[str, tuple[float, float, float, float], np.ndarray, list[np.ndarray]]


def _groups(
    raw: pd.DataFrame, network: str, column: str, algorithms: Sequence[str] | None
) -> tuple[list[int], float, list[Group]]:
    """Per algorithm on one network: its colour, x positions and ``column`` per fleet size.

    Returns the fleet sizes, the width of one algorithm's slot and the groups.
    """
    data = raw[raw["network"] == network]
    algs, fleets = _order(data, algorithms)
    colours = _colours(len(algs))
    width = 0.8 / max(len(algs), 1)
    groups: list[Group] = []
    for a, alg in enumerate(algs):
        mine = data[data["algorithm"] == alg]
        values = [mine.loc[mine["uavs"] == k, column].to_numpy(float) for k in fleets]
        pos = np.arange(len(fleets)) + (a - (len(algs) - 1) / 2) * width
        groups.append((alg, colours[a], pos, values))
    return fleets, width, groups


def _finish(ax: Axes, fleets: list[int], ylabel: str, title: str) -> Axes:
    ax.set_xticks(np.arange(len(fleets)), [f"{k} UAVs" for k in fleets])
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def plot_coverage_boxes(
    raw: pd.DataFrame,
    network: str,
    *,
    algorithms: Sequence[str] | None = None,
    ax: Axes | None = None,
) -> Axes:
    """Box plots of coverage (%) per fleet size and algorithm on one network (Fig. 6)."""
    ax = _axes(ax)
    fleets, width, groups = _groups(raw, network, "coverage", algorithms)
    for alg, colour, pos, values in groups:
        box = ax.boxplot(
            [100.0 * v for v in values],
            positions=pos,
            widths=width * 0.85,
            patch_artist=True,
            manage_ticks=False,
            flierprops={"markersize": 3},
            medianprops={"color": "black"},
        )
        for patch in box["boxes"]:
            patch.set_facecolor(colour)
        ax.plot([], [], "s", color=colour, label=alg)
    return _finish(ax, fleets, "coverage (%)", f"coverage, {network} network")


def plot_metric_bars(
    raw: pd.DataFrame,
    network: str,
    column: str,
    *,
    algorithms: Sequence[str] | None = None,
    ylabel: str | None = None,
    log: bool = False,
    ax: Axes | None = None,
) -> Axes:
    """Bars of the mean of ``column`` over the draws, per fleet size and algorithm (Fig. 7).

    NaN values (e.g. a battery threshold never reached) are left out of the means;
    the error bars are one standard deviation (not drawn on a log scale).
    """
    ax = _axes(ax)
    fleets, width, groups = _groups(raw, network, column, algorithms)
    for alg, colour, pos, values in groups:
        finite = [v[np.isfinite(v)] for v in values]
        means = [float(v.mean()) if len(v) else np.nan for v in finite]
        stds = [float(v.std()) if len(v) else np.nan for v in finite]
        ax.bar(
            pos,
            means,
            width * 0.9,
            yerr=None if log else stds,
            color=colour,
            label=alg,
            capsize=2,
            error_kw={"elinewidth": 0.8},
        )
    if log:
        ax.set_yscale("log")
    return _finish(ax, fleets, ylabel or column, f"{network} network")


def _save(fig: Figure, stem: Path, formats: Sequence[str]) -> list[Path]:
    import matplotlib.pyplot as plt

    from swarmsearch.plotting.tours import save_figure_atomic

    out = []
    try:
        for ext in formats:
            path = stem.with_suffix(f".{ext}")
            save_figure_atomic(fig, path, dpi=110)
            out.append(path)
    finally:
        plt.close(fig)
    return out


def save_experiment_figures(
    raw: pd.DataFrame,
    outdir: str | Path,
    *,
    algorithms: Sequence[str] | None = None,
    formats: Sequence[str] = ("png", "svg"),
) -> list[Path]:
    """Write Fig. 6 (coverage boxes) and Fig. 7a-d (bars), one panel per network.

    Returns the files written: ``fig6-coverage``, ``fig7a-runtime``,
    ``fig7b-mean-distance``, ``fig7c-battery30``, ``fig7d-battery25`` in each format.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    outdir = Path(outdir)
    networks = list(dict.fromkeys(raw["network"]))
    size = (5.5 * len(networks), 4.2)
    written = []
    fig, axes = plt.subplots(1, len(networks), figsize=size, squeeze=False)
    for ax, net in zip(axes[0], networks, strict=True):
        plot_coverage_boxes(raw, net, algorithms=algorithms, ax=ax)
    fig.tight_layout()
    written += _save(fig, outdir / "fig6-coverage", formats)
    for stem, column, label, log in FIG7:
        fig, axes = plt.subplots(1, len(networks), figsize=size, squeeze=False)
        for ax, net in zip(axes[0], networks, strict=True):
            plot_metric_bars(raw, net, column, algorithms=algorithms, ylabel=label, log=log, ax=ax)
        fig.tight_layout()
        written += _save(fig, outdir / stem, formats)
    return written
