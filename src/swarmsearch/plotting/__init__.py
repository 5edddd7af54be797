"""Plots: one function per figure, each taking ``ax=None``."""

from swarmsearch.plotting.experiments import (
    plot_coverage_boxes,
    plot_metric_bars,
    save_experiment_figures,
)
from swarmsearch.plotting.tours import plot_plan, save_plan_figure

__all__ = [
    "plot_coverage_boxes",
    "plot_metric_bars",
    "plot_plan",
    "save_experiment_figures",
    "save_plan_figure",
]
