"""Bounds on the numbers the loaders accept (light: no heavy imports, for the CLI too)."""

#: Largest speed (m/s) and time (s) the loaders accept: far above any UAV, far below
#: anything that would overflow a sum.
MAX_SPEED = 1000.0
MAX_SECONDS = 1e7
