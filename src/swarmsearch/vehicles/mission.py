"""One UAV's tour as a MAVLink mission: take off, fly the waypoints, return to launch.

This is the single definition of the mission every MAVLink consumer gets (the
QGroundControl ``.plan`` and ``QGC WPL 110`` exports and the upload), so a file and
an upload of the same tour never differ.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from swarmsearch.errors import SwarmSearchError
from swarmsearch.geo import GeoFrame, flown_path, frame_of
from swarmsearch.plan import Plan

#: MAVLink commands and frames used here.
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LOITER_UNLIM = 17
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_FRAME_GLOBAL = 0
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_FRAME_MISSION = 2
MAV_MISSION_TYPE_MISSION = 0

#: Most mission items an autopilot stores: PX4 keeps 2,000 on NuttX boards (dataman);
#: a longer mission is refused before any file or upload.
MAX_MISSION_ITEMS = 2000


@dataclasses.dataclass(frozen=True)
class MissionItem:
    """A MAVLink mission item (the fields of ``MISSION_ITEM_INT``), position in degrees.

    ``lat``/``lon`` are WGS 84 degrees and ``alt`` metres in ``frame``; :attr:`x` and
    :attr:`y` give the ``1e7``-scaled integers MAVLink sends.
    """

    seq: int
    command: int
    frame: int = MAV_FRAME_GLOBAL_RELATIVE_ALT
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    lat: float = 0.0
    lon: float = 0.0
    alt: float = 0.0
    mission_type: int = MAV_MISSION_TYPE_MISSION

    @property
    def x(self) -> int:
        """Latitude in degrees * 1e7, as sent in ``MISSION_ITEM_INT``."""
        return round(self.lat * 1e7)

    @property
    def y(self) -> int:
        """Longitude in degrees * 1e7, as sent in ``MISSION_ITEM_INT``."""
        return round(self.lon * 1e7)


def mission_nodes(plan: Plan, k: int) -> list[int]:
    """The nodes UAV ``k`` flies to as waypoints: its tour without the source at either end."""
    if not 0 <= k < len(plan.tours):
        raise SwarmSearchError(f"UAV {k + 1}: the plan has UAVs 1..{len(plan.tours)}")
    tour = list(plan.tours[k])
    s = plan.instance.source
    while tour and tour[0] == s:
        tour.pop(0)
    while tour and tour[-1] == s:
        tour.pop()
    return tour


def mission_points(plan: Plan, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Every position UAV ``k`` flies to, in local metres, and which are visits.

    The tour's nodes without the source at either end (:func:`mission_nodes`), with the
    via-points of every routed leg inserted (:func:`swarmsearch.geo.flown_path`) - the
    legs from the launch point and back to it included, so a return-to-launch from the
    last point flies a free straight leg. Via-points are plain waypoints (``visit``
    False): they are not counted as visits and get no camera action.
    """
    mission_nodes(plan, k)  # checks k
    inst = plan.instance
    tour = list(plan.tours[k])
    path, visit = flown_path(inst, inst.coords[np.asarray(tour, dtype=np.intp)])
    lo = 1 if tour[0] == inst.source else 0
    hi = len(path) - 1 if tour[-1] == inst.source else len(path)
    if hi <= lo:
        return np.empty((0, 2)), np.zeros(0, dtype=bool)
    return path[lo:hi], visit[lo:hi]


def home_item(frame: GeoFrame, seq: int = 0) -> MissionItem:
    """The home position (launch point) as an absolute-frame waypoint at ground level."""
    return MissionItem(
        seq=seq, command=MAV_CMD_NAV_WAYPOINT, frame=MAV_FRAME_GLOBAL, lat=frame.lat, lon=frame.lon
    )


def uav_mission(plan: Plan, k: int) -> list[MissionItem]:
    """UAV ``k``'s mission: takeoff over the launch point, its planned speed
    (:func:`swarmsearch.export._common.speed_item`), one waypoint per node (and per
    via-point of a routed leg, :func:`mission_points`), RTL.

    Altitudes are relative to the launch point (``MAV_FRAME_GLOBAL_RELATIVE_ALT``).

    Raises
    ------
    SwarmSearchError
        If the instance has no geographic frame, UAV ``k`` stays home in this plan, or
        the mission is longer than :data:`MAX_MISSION_ITEMS`.
    """
    frame = frame_of(plan.instance)
    nodes = mission_nodes(plan, k)
    if not nodes:
        raise SwarmSearchError(f"UAV {k + 1} stays home in this plan: it has no waypoints")
    points = mission_points(plan, k)[0]
    lonlat = frame.to_lonlat(points)
    heights = frame.heights(points)  # above the launch point (ground-following with a DEM)
    h = frame.altitude
    items = [
        MissionItem(
            seq=0,
            command=MAV_CMD_NAV_TAKEOFF,
            current=1,
            param4=float("nan"),
            lat=frame.lat,
            lon=frame.lon,
            alt=h,
        )
    ]
    from swarmsearch.export._common import speed_item  # here: export imports this module

    items.append(speed_item(plan, k, seq=len(items)))
    for (lon, lat), alt in zip(lonlat, heights, strict=True):
        items.append(
            MissionItem(
                seq=len(items),
                command=MAV_CMD_NAV_WAYPOINT,
                param4=float("nan"),
                lat=float(lat),
                lon=float(lon),
                alt=float(alt),
            )
        )
    items.append(
        MissionItem(seq=len(items), command=MAV_CMD_NAV_RETURN_TO_LAUNCH, frame=MAV_FRAME_MISSION)
    )
    if len(items) + 1 > MAX_MISSION_ITEMS:  # + 1: the home item of ArduPilot and WPL files
        raise SwarmSearchError(
            f"UAV {k + 1}'s mission has {len(items) + 1} items, more than the "
            f"{MAX_MISSION_ITEMS} an autopilot stores (PX4 on NuttX boards): plan with more "
            "UAVs or shorter budgets, or split the area, so that each tour is shorter"
        )
    return items


def flying_uavs(plan: Plan) -> list[int]:
    """Indices of the UAVs that leave home in this plan."""
    return [k for k in range(len(plan.tours)) if mission_nodes(plan, k)]


def with_home(items: list[MissionItem], frame: GeoFrame) -> list[MissionItem]:
    """``items`` after a home item at seq 0 (the ArduPilot and ``QGC WPL`` convention).

    The home item is the current one; the autopilot replaces it with its real home.
    """
    shifted = [dataclasses.replace(it, seq=it.seq + 1, current=0) for it in items]
    return [dataclasses.replace(home_item(frame), current=1), *shifted]
