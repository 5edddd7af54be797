"""Estimating the wind from telemetry, for replanning with the wind the fleet meets.

Three kinds of observation, all in the instance's east/north metres frame, used in
this order of preference:

- **the autopilot's own estimate** (ArduPilot ``WIND``, PX4 ``WIND_COV``): its
  filter fuses more than the C2 sees (attitude, drag, an airspeed sensor), and on a
  multicopter the heading is where the nose points, not the air velocity, so its air
  data do not give the wind; the estimate is the mean over the window.
- **air data**: a vehicle that reports its ground velocity ``g``, airspeed ``v`` and
  heading ``h`` (MAVLink ``GLOBAL_POSITION_INT`` + ``VFR_HUD``) gives the wind
  directly: ``w = g - v (sin h, cos h)``. The estimate is the mean over the window.
- **tracks**: a vehicle that only reports positions, flying a straight leg of known
  direction ``u`` at its known airspeed ``v``, shows a ground speed ``s`` along it. The
  wind triangle says ``|s u - w| = v``, one equation per observation in the two
  unknowns ``(wx, wy)``; legs in at least two directions (a lawnmower's rows and
  steps, or two UAVs) fix the wind, found by robust nonlinear least squares
  (:func:`scipy.optimize.least_squares`).

:class:`WindEstimator` keeps the observations of the last ``window`` seconds and
:meth:`WindEstimator.estimate` returns the wind, or ``None`` while the data cannot
tell it. The mission engine (:mod:`swarmsearch.c2.mission`) feeds it every report
and replans when the estimate moves away from the wind it planned with.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np
from scipy.optimize import least_squares

#: Smallest spread of leg directions (the smaller singular value of the unit vectors,
#: normalised) for which track observations fix both wind components.
MIN_SPREAD = 0.2


@dataclasses.dataclass(frozen=True)
class Observation:
    """One observation: the autopilot's wind (``kind == "autopilot"``), air data
    (``"air"``) or a track (``"track"``)."""

    clock: float
    kind: str
    ux: float  # autopilot, air: wind x; track: unit leg direction x
    uy: float  # autopilot, air: wind y; track: unit leg direction y
    ground_speed: float = 0.0
    airspeed: float = 0.0


def wind_from_air_data(
    velocity: tuple[float, float], airspeed: float, heading_deg: float
) -> tuple[float, float]:
    """The wind ``g - a`` from a ground velocity and the air velocity of airspeed/heading."""
    h = math.radians(heading_deg)
    return (velocity[0] - airspeed * math.sin(h), velocity[1] - airspeed * math.cos(h))


def wind_from_tracks(
    directions: np.ndarray, ground_speeds: np.ndarray, airspeeds: np.ndarray
) -> tuple[float, float] | None:
    """Least-squares wind from ground speeds along legs of known direction.

    Parameters
    ----------
    directions
        Unit vectors of the legs, shape ``(m, 2)``.
    ground_speeds, airspeeds
        Speed over the ground along each leg, and the airspeed flown, in m/s.

    Returns
    -------
    tuple of float or None
        ``(wx, wy)``, or ``None`` when the legs do not span two directions.

    Examples
    --------
    >>> u = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]])
    >>> wx, wy = wind_from_tracks(u, np.array([13.0, 7.0, 9.539392]), np.full(3, 10.0))
    >>> round(wx, 3) + 0.0, round(wy, 3) + 0.0
    (3.0, 0.0)
    """
    u = np.asarray(directions, dtype=np.float64).reshape(-1, 2)
    s = np.asarray(ground_speeds, dtype=np.float64)
    v = np.asarray(airspeeds, dtype=np.float64)
    if len(u) < 2:
        return None
    spread = np.linalg.svd(u, compute_uv=False)
    if spread[-1] / math.sqrt(len(u)) < MIN_SPREAD:
        return None

    def residuals(w: np.ndarray) -> np.ndarray:
        return np.hypot(s * u[:, 0] - w[0], s * u[:, 1] - w[1]) - v

    # soft L1: a few observations spoilt by a turn or a gust do not drag the estimate
    fit = least_squares(residuals, np.zeros(2), loss="soft_l1", f_scale=0.5)
    if not fit.success or not np.all(np.isfinite(fit.x)):
        return None
    return float(fit.x[0]), float(fit.x[1])


class WindEstimator:
    """Wind from the telemetry of the last ``window`` seconds (see the module docstring).

    Parameters
    ----------
    window
        Seconds of observations kept.
    min_air, min_tracks
        Fewest air-data or track observations an estimate needs.
    """

    def __init__(self, window: float = 120.0, min_air: int = 3, min_tracks: int = 6) -> None:
        self.window = float(window)
        self.min_air = int(min_air)
        self.min_tracks = int(min_tracks)
        self.observations: collections.deque[Observation] = collections.deque()

    def add_wind(self, clock: float, wind: tuple[float, float]) -> None:
        """The autopilot's own wind estimate ``(wx, wy)`` m/s."""
        if all(math.isfinite(float(x)) for x in wind):
            self._add(Observation(clock, "autopilot", float(wind[0]), float(wind[1])))

    def add_air(
        self, clock: float, velocity: tuple[float, float], airspeed: float, heading_deg: float
    ) -> None:
        """A report with ground velocity, airspeed and heading."""
        values = (*velocity, airspeed, heading_deg)
        if all(math.isfinite(float(x)) for x in values) and airspeed >= 0:
            wx, wy = wind_from_air_data(velocity, airspeed, heading_deg)
            self._add(Observation(clock, "air", wx, wy))

    def add_track(
        self, clock: float, direction: tuple[float, float], ground_speed: float, airspeed: float
    ) -> None:
        """Steady flight along a leg of unit ``direction`` at ``ground_speed``."""
        values = (*direction, ground_speed, airspeed)
        if all(math.isfinite(float(x)) for x in values) and ground_speed > 0 and airspeed > 0:
            norm = math.hypot(*direction)
            if norm > 0:
                ux, uy = direction[0] / norm, direction[1] / norm
                self._add(Observation(clock, "track", ux, uy, ground_speed, airspeed))

    def _add(self, obs: Observation) -> None:
        self.observations.append(obs)
        while self.observations and self.observations[0].clock < obs.clock - self.window:
            self.observations.popleft()

    def estimate(self) -> tuple[float, float] | None:
        """The wind ``(wx, wy)`` in m/s, or ``None`` while the observations cannot tell.

        The autopilot's estimates if there are ``min_air`` of them, else the air data
        if there are ``min_air``, else the tracks.
        """
        for kind in ("autopilot", "air"):
            direct = [o for o in self.observations if o.kind == kind]
            if len(direct) >= self.min_air:
                return (
                    float(np.mean([o.ux for o in direct])),
                    float(np.mean([o.uy for o in direct])),
                )
        tracks = [o for o in self.observations if o.kind == "track"]
        if len(tracks) < self.min_tracks:
            return None
        return wind_from_tracks(
            np.array([[o.ux, o.uy] for o in tracks]),
            np.array([o.ground_speed for o in tracks]),
            np.array([o.airspeed for o in tracks]),
        )
