"""QGroundControl ``.plan`` files: one per flying UAV.

The mission is :func:`~swarmsearch.vehicles.mission.uav_mission` (takeoff, the UAV's
planned airspeed as ``DO_CHANGE_SPEED``, one ``NAV_WAYPOINT`` per node at the frame's
altitude relative to launch, RTL) written as ``SimpleItem``s (via-points of routed legs
are plain waypoints); the mission's ``cruiseSpeed`` and ``hoverSpeed`` are that airspeed
too. The geofence is the inclusion polygon of the search area joined to the launch point
and grown by the fence margin, and one exclusion polygon per zone (see
:func:`swarmsearch.export._common.fence`); there are no rally points.
"""

from __future__ import annotations

import json
import math
from typing import Any

from shapely.geometry import Polygon

from swarmsearch.export._common import fence, geo_frame, uav_name, uav_speed
from swarmsearch.geo import GeoFrame
from swarmsearch.plan import Plan
from swarmsearch.vehicles.mission import MissionItem, flying_uavs, uav_mission

#: ``MAV_AUTOPILOT_PX4`` and ``MAV_TYPE_QUADROTOR``, what QGC writes for a PX4 quad.
FIRMWARE_PX4 = 12
VEHICLE_QUADROTOR = 2


def _param(value: float) -> float | None:
    """QGC writes NaN parameters (e.g. "keep the current yaw") as ``null``."""
    return None if math.isnan(value) else value


def simple_item(item: MissionItem) -> dict[str, Any]:
    """A mission item as a QGC ``SimpleItem``."""
    return {
        "type": "SimpleItem",
        "autoContinue": bool(item.autocontinue),
        "command": item.command,
        "doJumpId": item.seq + 1,
        "frame": item.frame,
        "params": [
            _param(v)
            for v in (
                item.param1,
                item.param2,
                item.param3,
                item.param4,
                item.lat,
                item.lon,
                item.alt,
            )
        ],
        "Altitude": item.alt,
        "AltitudeMode": 1,
        "AMSLAltAboveTerrain": None,
    }


def _launch_amsl(frame: GeoFrame) -> float:
    terrain = frame.terrain_model()
    return 0 if terrain is None else round(terrain.launch, 2)


def _fence_polygon(poly: Polygon, inclusion: bool) -> dict[str, Any]:
    # QGC vertices are [lat, lon], without repeating the first one.
    ring = list(poly.exterior.coords)[:-1]
    return {"inclusion": inclusion, "version": 1, "polygon": [[lat, lon] for lon, lat in ring]}


def plan_document(plan: Plan, k: int) -> dict[str, Any]:
    """The ``.plan`` JSON document of UAV ``k``."""
    frame = geo_frame(plan)
    inside, outside = fence(plan)
    speed = uav_speed(plan, k)  # the same as the mission's DO_CHANGE_SPEED item
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {
            "version": 2,
            "firmwareType": FIRMWARE_PX4,
            "vehicleType": VEHICLE_QUADROTOR,
            "cruiseSpeed": speed,
            "hoverSpeed": speed,
            "globalPlanAltitudeMode": 1,
            # Ground altitude (AMSL) of the launch point: from the DEM, else unknown (0,
            # as QGC does offline).
            "plannedHomePosition": [frame.lat, frame.lon, _launch_amsl(frame)],
            "items": [simple_item(it) for it in uav_mission(plan, k)],
        },
        "geoFence": {
            "version": 2,
            "circles": [],
            "polygons": [_fence_polygon(p, True) for p in inside]
            + [_fence_polygon(p, False) for p in outside],
        },
        "rallyPoints": {"version": 2, "points": []},
    }


def render(plan: Plan, stem: str) -> dict[str, bytes]:
    """One ``.plan`` file per flying UAV."""
    return {
        uav_name(stem, k, ".plan"): json.dumps(plan_document(plan, k), indent=2).encode()
        for k in flying_uavs(plan)
    }
