"""Talking to real vehicles: a small interface the command line and the C2 server share.

A :class:`Vehicle` is a connected autopilot that takes a mission. :func:`connect`
opens one over MAVLink (MAVSDK); missions come from
:func:`swarmsearch.vehicles.mission.uav_mission`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from swarmsearch.vehicles.mission import MissionItem, flying_uavs, mission_nodes, uav_mission


class Vehicle(Protocol):
    """A connected vehicle that accepts missions."""

    @property
    def system_id(self) -> int:
        """The vehicle's MAVLink system id."""
        ...

    def upload_mission(self, items: Sequence[MissionItem]) -> None:
        """Replace the vehicle's mission with ``items`` (raises ``SwarmSearchError``)."""
        ...

    def close(self) -> None:
        """Release the connection."""
        ...


def connect(url: str, timeout: float = 10.0) -> Vehicle:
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


__all__ = ["MissionItem", "Vehicle", "connect", "flying_uavs", "mission_nodes", "uav_mission"]
