"""Flight-model options of ``swarmsearch generate`` and ``swarmsearch area``.

The options are read as text and checked here, so that bad input ends in one line
(``swarmsearch: error: --wind ...``, exit 2) before any file is written:

- ``--speeds M1,M2,...``: cruise airspeed of each UAV in m/s (one per UAV);
- ``--wind SPEED@FROM_DEG``: a steady wind of ``SPEED`` m/s blowing *from* ``FROM_DEG``
  degrees true (meteorological, as a forecast gives it), stored as the vector the air
  moves towards in the instance's east/north metres (:func:`swarmsearch.flight.wind_from`);
- ``--waypoint-time S``: seconds of overhead per visited waypoint;
- ``generate``: ``--takeoff-time S`` and ``--landing-time S`` (a number, or one per UAV);
- ``area``: ``--climb-rate`` and ``--descent-rate`` in m/s, which with ``--altitude``
  give each sortie's take-off time ``altitude / climb`` and landing time
  ``altitude / descent`` (seconds, stored in the instance); with ``--dem`` they also
  cap the climbs and descents of the legs between waypoints at different heights
  (:class:`swarmsearch.flight.Vertical`; default 2.5 and 1.5 m/s over terrain).

The instance then validates the whole flight model (e.g. a wind at or above a UAV's
airspeed is refused with the UAV named).
"""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING, Any

from swarmsearch.errors import SwarmSearchError
from swarmsearch.flight import MAX_VERTICAL_RATE, wind_from, wind_report
from swarmsearch.limits import MAX_SECONDS, MAX_SPEED

if TYPE_CHECKING:
    from swarmsearch.instance import Instance


def number(text: str, option: str, *, positive: bool = False, limit: float = math.inf) -> float:
    """A finite number from an option's text (``> 0`` with ``positive``, else ``>= 0``)."""
    try:
        value = float(text)
    except ValueError:
        raise SwarmSearchError(f"{option} {text!r}: not a number") from None
    if not math.isfinite(value):
        raise SwarmSearchError(f"{option} {text!r}: must be a finite number")
    if positive and not value > 0:
        raise SwarmSearchError(f"{option} {text!r}: must be positive")
    if value < 0:
        raise SwarmSearchError(f"{option} {text!r}: must not be negative")
    if value > limit:
        raise SwarmSearchError(f"{option} {text!r}: above the limit of {limit:g}")
    return value


def numbers(
    text: str, option: str, *, positive: bool = False, limit: float = math.inf
) -> list[float]:
    """A comma-separated list of :func:`number`."""
    parts = [p.strip() for p in text.split(",")]
    if not text.strip() or any(not p for p in parts):
        raise SwarmSearchError(f"{option} {text!r}: expected numbers separated by commas")
    return [number(p, option, positive=positive, limit=limit) for p in parts]


def parse_wind(text: str, option: str = "--wind") -> tuple[float, float]:
    """``SPEED@FROM_DEG`` -> the wind vector ``(wx, wy)`` in m/s (towards east, north).

    Examples
    --------
    >>> wx, wy = parse_wind("5@270")  # a west wind blows towards the east
    >>> round(wx, 9), round(wy, 9)
    (5.0, 0.0)
    """
    speed, sep, direction = text.partition("@")
    if not sep:
        raise SwarmSearchError(
            f"{option} {text!r}: expected SPEED@FROM_DEG, e.g. 6@270 "
            "(6 m/s from the west; degrees true, the direction the wind blows from)"
        )
    strength = number(speed, f"{option} speed", limit=MAX_SPEED)
    heading = number(direction, f"{option} direction", limit=360.0)
    return wind_from(strength, heading)


def _per_uav(text: str, option: str, count: int, **kw: Any) -> list[float]:
    values = numbers(text, option, **kw)
    if len(values) == 1:
        return values * count
    if len(values) != count:
        raise SwarmSearchError(f"{option} gives {len(values)} values but there are {count} UAVs")
    return values


def add_flight_options(parser: argparse.ArgumentParser, geographic: bool) -> None:
    """Add the flight-model options (``geographic``: climb and descent rates, else times)."""
    group = parser.add_argument_group("flight model (default: still air, no overheads)")
    group.add_argument("--speeds", metavar="M1,M2,...", help="airspeed of each UAV in m/s")
    group.add_argument(
        "--wind",
        metavar="SPEED@FROM_DEG",
        help="steady wind: m/s @ the direction it blows from, degrees true (e.g. 6@270)",
    )
    if geographic:
        group.add_argument("--climb-rate", metavar="M/S", help="m/s: take-off = altitude / rate")
        group.add_argument("--descent-rate", metavar="M/S", help="m/s: landing = altitude / rate")
    else:
        group.add_argument("--takeoff-time", metavar="S", help="s per sortie (or one per UAV)")
        group.add_argument("--landing-time", metavar="S", help="s per sortie (or one per UAV)")
    group.add_argument("--waypoint-time", metavar="S", help="s of overhead per waypoint")


def flight_changes(args: argparse.Namespace, n_uavs: int) -> dict[str, Any]:
    """The instance fields the flight-model options set (only those given).

    Raises
    ------
    SwarmSearchError
        For a malformed, negative, non-finite or mis-sized value.
    """
    changes: dict[str, Any] = {}
    if args.speeds is not None:
        speeds = numbers(args.speeds, "--speeds", positive=True, limit=MAX_SPEED)
        if len(speeds) != n_uavs:
            raise SwarmSearchError(
                f"--speeds gives {len(speeds)} speeds but there are {n_uavs} UAVs"
            )
        changes["speeds"] = speeds
    if args.wind is not None:
        changes["wind"] = parse_wind(args.wind)
    altitude = getattr(args, "altitude", None)
    for rate, field in (("climb_rate", "takeoff_time"), ("descent_rate", "landing_time")):
        text = getattr(args, rate, None)
        if text is not None:
            option = "--" + rate.replace("_", "-")
            value = number(text, option, positive=True, limit=MAX_VERTICAL_RATE)
            if altitude is None:
                raise SwarmSearchError(f"{option} needs an --altitude")
            changes[field] = float(altitude) / value
            changes[rate] = value  # the legs' climbs and descents over terrain too
    for field in ("takeoff_time", "landing_time"):
        text = getattr(args, field, None)
        if text is not None:
            option = "--" + field.replace("_", "-")
            changes[field] = _per_uav(text, option, n_uavs, limit=MAX_SECONDS)
    if args.waypoint_time is not None:
        changes["waypoint_time"] = number(args.waypoint_time, "--waypoint-time", limit=MAX_SECONDS)
    return changes


def with_flight_options(inst: Instance, args: argparse.Namespace) -> Instance:
    """``inst`` with the flight-model options applied and validated by the instance."""
    changes = flight_changes(args, inst.n_uavs)
    return inst.replace(**changes) if changes else inst


def describe(inst: Instance) -> str:
    """A few words on the flight model of ``inst`` (empty without one)."""
    if not inst.has_flight_model:
        return ""
    parts = []
    if len(set(inst.speeds)) > 1 or inst.speeds[0] != inst.speed:
        parts.append("airspeeds " + ", ".join(f"{v:g}" for v in inst.speeds) + " m/s")
    if not inst.calm:
        speed, origin = wind_report(inst.wind)
        parts.append(f"wind {speed:.1f} m/s from {origin:.0f} deg")
    for label, values in (("take-off", inst.takeoff_time), ("landing", inst.landing_time)):
        if any(values):
            shown = sorted(set(values))
            parts.append(f"{label} " + "/".join(f"{v:.0f}" for v in shown) + " s")
    if inst.waypoint_time:
        parts.append(f"{inst.waypoint_time:g} s per waypoint")
    vertical = inst.vertical
    if vertical is not None:
        given = inst.climb_rate is not None and inst.descent_rate is not None
        parts.append(
            f"climbs over terrain at {vertical.climb_rate:g} m/s up, "
            f"{vertical.descent_rate:g} m/s down" + ("" if given else " (default rates)")
        )
    return "flight model: " + ", ".join(parts)
