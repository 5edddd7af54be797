"""MAVLink plain-text missions (``QGC WPL 110``): one per flying UAV.

Twelve tab-separated columns per row - ``seq current frame command p1 p2 p3 p4 lat lon
alt autocontinue`` - and row 0 is the home position (the launch point), as ArduPilot,
Mission Planner and pymavlink expect; rows 1.. are
:func:`~swarmsearch.vehicles.mission.uav_mission`.
"""

from __future__ import annotations

import math

from swarmsearch.export._common import geo_frame, uav_name
from swarmsearch.plan import Plan
from swarmsearch.vehicles.mission import MissionItem, flying_uavs, uav_mission, with_home

HEADER = "QGC WPL 110"


def _number(value: float, digits: int) -> str:
    # NaN parameters ("unchanged") are written as 0: not every reader parses "nan".
    return f"{0.0 if math.isnan(value) else value:.{digits}f}"


def row(item: MissionItem) -> str:
    """One mission item as a ``QGC WPL 110`` row (lat/lon to 1e-9 degrees, 0.1 mm)."""
    fields = [str(item.seq), str(item.current), str(item.frame), str(item.command)]
    fields += [_number(p, 8) for p in (item.param1, item.param2, item.param3, item.param4)]
    fields += [_number(item.lat, 9), _number(item.lon, 9), _number(item.alt, 6)]
    fields.append(str(item.autocontinue))
    return "\t".join(fields)


def mission_text(plan: Plan, k: int) -> str:
    """The ``QGC WPL 110`` text of UAV ``k``'s mission, home first."""
    items = with_home(uav_mission(plan, k), geo_frame(plan))
    return "\n".join([HEADER, *(row(it) for it in items)]) + "\n"


def render(plan: Plan, stem: str) -> dict[str, bytes]:
    """One ``.waypoints`` file per flying UAV."""
    return {
        uav_name(stem, k, ".waypoints"): mission_text(plan, k).encode() for k in flying_uavs(plan)
    }
