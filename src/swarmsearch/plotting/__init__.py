"""Plots: one function per figure, each taking ``ax=None``."""

from swarmsearch.plotting.tours import plot_plan, save_plan_figure

__all__ = ["plot_plan", "save_plan_figure"]
