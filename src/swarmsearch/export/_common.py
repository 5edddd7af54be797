"""What every exporter needs: the frame, the tours in lon/lat, file names and writing."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from swarmsearch.errors import SwarmSearchError
from swarmsearch.geo import Area, GeoFrame, frame_of
from swarmsearch.plan import Plan

if TYPE_CHECKING:
    from swarmsearch.vehicles.mission import MissionItem

#: ``MAV_CMD_DO_CHANGE_SPEED`` and its speed types (param1).
MAV_CMD_DO_CHANGE_SPEED = 178
SPEED_TYPE_AIRSPEED = 0
SPEED_TYPE_GROUND_SPEED = 1

#: Line colours per UAV as RGB hex (matplotlib's tab10).
COLOURS = (
    "1f77b4",
    "ff7f0e",
    "2ca02c",
    "d62728",
    "9467bd",
    "8c564b",
    "e377c2",
    "7f7f7f",
    "bcbd22",
    "17becf",
)


def geo_frame(plan: Plan) -> GeoFrame:
    """The plan's geographic frame, with a message fit for the ``export`` command."""
    try:
        return frame_of(plan.instance)
    except SwarmSearchError as err:
        raise SwarmSearchError(f"cannot export a mission: {err}") from None


def colour(k: int) -> str:
    """RGB hex colour of UAV ``k``."""
    return COLOURS[k % len(COLOURS)]


def tour_lonlat(plan: Plan, k: int) -> np.ndarray:
    """UAV ``k``'s whole tour (start and return included) in lon/lat, shape ``(m, 2)``."""
    frame = geo_frame(plan)
    return frame.to_lonlat(plan.instance.coords[np.asarray(plan.tours[k], dtype=np.intp)])


def uav_speed(plan: Plan, k: int) -> float:
    """Cruise airspeed in m/s that UAV ``k`` was planned at (the instance's ``speeds[k]``)."""
    return float(plan.instance.speeds[k])


def speed_item(plan: Plan, k: int, seq: int) -> MissionItem:
    """``MAV_CMD_DO_CHANGE_SPEED`` setting UAV ``k``'s planned cruise speed, as *airspeed*.

    The plan's leg times assume the UAV holds its airspeed ``speeds[k]`` and crabs into
    the instance's wind, so the item states speed type 0 (airspeed, param1) and the speed
    in m/s (param2); throttle -1 (param3: unchanged) and param4 0 (an absolute speed).
    Every MAVLink mission (QGC ``.plan``, ``QGC WPL 110``, ``upload`` and the C2's MAVLink
    fleet) puts it right after the takeoff, before the first waypoint.

    Fixed-wing autopilots hold the airspeed, so they fly the planned leg times. Multicopter
    firmware (ArduCopter, PX4) takes the value as its horizontal cruise speed and holds it
    over the ground: in wind such a vehicle flies every leg at the still-air time, and a
    closed tour then takes no longer than planned (wind lengthens every closed tour).
    """
    from swarmsearch.vehicles.mission import MAV_FRAME_MISSION, MissionItem

    return MissionItem(
        seq=seq,
        command=MAV_CMD_DO_CHANGE_SPEED,
        frame=MAV_FRAME_MISSION,
        param1=float(SPEED_TYPE_AIRSPEED),
        param2=uav_speed(plan, k),
        param3=-1.0,
        param4=0.0,
    )


def uav_name(stem: str, k: int, suffix: str) -> str:
    """File name of UAV ``k``'s mission (UAVs numbered from 1 in file names)."""
    return f"{stem}-uav{k + 1}{suffix}"


def polygons(area: Area) -> list[Polygon]:
    """The polygons of an area."""
    return list(area.geoms) if hasattr(area, "geoms") else [area]


def fence(plan: Plan) -> list[Polygon]:
    """Inclusion geofence polygons (lon/lat): the search area, if it holds every flight.

    A fence must hold the launch point and every straight leg between waypoints, or
    the autopilot refuses to arm or aborts the mission. When the search area does
    not (a launch point outside it, a leg across a hole or a bay), the fence is the
    convex hull of the area and the launch point, which holds every leg.
    """
    frame = geo_frame(plan)
    area = frame.area_geometry()
    tolerance = 1e-7  # degrees, about 1 cm: points on the boundary count as inside
    holder = area.buffer(tolerance)
    legs = [tour_lonlat(plan, k) for k in range(len(plan.tours))]
    if all(holder.covers(LineString(leg)) for leg in legs if len(leg) > 1):
        return [Polygon(p.exterior) for p in polygons(area)]
    hull = shapely.convex_hull(shapely.union_all([area, shapely.Point(frame.lon, frame.lat)]))
    return [Polygon(hull.exterior)] if isinstance(hull, Polygon) else []


def write_files(outdir: str | Path, files: Mapping[str, bytes]) -> list[Path]:
    """Write each file atomically (temporary file, then rename) into ``outdir``."""
    out = Path(outdir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise SwarmSearchError(f"{out}: cannot create the folder: {err}") from None
    written = []
    for name, data in files.items():
        path = out / name
        fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=out)
        try:
            os.fchmod(fd, 0o644)
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
            os.replace(tmp, path)
        except OSError as err:
            Path(tmp).unlink(missing_ok=True)
            raise SwarmSearchError(f"{path}: cannot write: {err}") from None
        written.append(path)
    return written
