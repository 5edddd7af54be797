"""Vehicles: the one protocol every fleet implements, missions and MAVLink links.

:mod:`swarmsearch.vehicles.protocol` declares what the C2 engine needs from a fleet
(:class:`Fleet`, :class:`Telemetry`) and what a MAVLink fleet needs from one
autopilot (:class:`Autopilot`, a :class:`Vehicle` that also reports telemetry and
takes commands). :func:`connect` opens one over MAVLink (MAVSDK); missions come from
:func:`swarmsearch.vehicles.mission.uav_mission` (imported on first use: it needs the
geographic stack).
"""

from __future__ import annotations

from typing import Any

from swarmsearch.vehicles.protocol import MODES, Autopilot, Fleet, Notice, Telemetry, Vehicle

_MISSION = ("MissionItem", "flying_uavs", "mission_nodes", "uav_mission")


def connect(url: str, timeout: float = 10.0) -> Autopilot:
    """Connect to the first autopilot that answers on a MAVLink connection.

    Parameters
    ----------
    url
        A MAVSDK connection URL, e.g. ``udpin://0.0.0.0:14540`` or
        ``serial:///dev/ttyUSB0:57600``.
    timeout
        Seconds to wait for a vehicle's heartbeat, and for each transfer.

    Raises
    ------
    SwarmSearchError
        If MAVSDK is not installed, the URL is refused or no vehicle answers in time.
    """
    from swarmsearch.vehicles.mavsdk_link import MavsdkVehicle

    return MavsdkVehicle(url, timeout)


def __getattr__(name: str) -> Any:
    """The mission helpers without importing the geographic stack up front."""
    if name in _MISSION:
        from swarmsearch.vehicles import mission

        return getattr(mission, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "MODES",
    "Autopilot",
    "Fleet",
    "MissionItem",
    "Notice",
    "Telemetry",
    "Vehicle",
    "connect",
    "flying_uavs",
    "mission_nodes",
    "uav_mission",
]
