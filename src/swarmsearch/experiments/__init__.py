"""Experiments: pure functions of (scenario, seed, planner) -> rows of metrics."""
