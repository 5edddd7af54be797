"""What every exporter needs: the frame, the tours in lon/lat, file names and writing."""

from __future__ import annotations

import itertools
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import LineString, MultiPolygon, Polygon
from shapely.geometry.polygon import orient

from swarmsearch.errors import SwarmSearchError
from swarmsearch.geo import FENCE_MARGIN, Area, GeoFrame, fence_polygon, flown_path, frame_of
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
    """UAV ``k``'s whole flown track (start and return included, via-points of routed
    legs inserted: :func:`swarmsearch.geo.flown_path`) in lon/lat, shape ``(m, 2)``."""
    frame = geo_frame(plan)
    inst = plan.instance
    path, _ = flown_path(inst, inst.coords[np.asarray(plan.tours[k], dtype=np.intp)])
    return frame.to_lonlat(path)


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


#: Most vertices per fence polygon: PX4 keeps 64 fence points on small (NuttX) boards.
FENCE_VERTICES = 60


def _few_vertices(poly: Polygon, outward: bool) -> Polygon:
    """``poly`` simplified to at most :data:`FENCE_VERTICES` vertices, never smaller
    (``outward``: it still holds ``poly``) or never larger than it (inward)."""
    tol = 0.5
    while True:
        grown = poly.buffer(tol if outward else -tol, join_style="mitre")
        simple = grown.simplify(tol)
        parts = polygons(simple) if not simple.is_empty else []
        if len(parts) == 1 and len(parts[0].exterior.coords) - 1 <= FENCE_VERTICES:
            return Polygon(parts[0].exterior)
        tol *= 2.0


def fence(plan: Plan) -> tuple[list[Polygon], list[Polygon]]:
    """The geofence in lon/lat: inclusion polygons and one exclusion polygon per zone.

    The inclusion fence is the search area joined to the launch point
    (:func:`swarmsearch.geo.fence_polygon`: each part's convex hull with the launch
    point) grown by the fence margin, computed in local metres so that it is right
    across the antimeridian and near the poles; if a flown leg (via-points included)
    leaves it - an instance made before routing - it grows to the hull of the legs.
    Each polygon has at most :data:`FENCE_VERTICES` vertices and is cut at the
    antimeridian (an autopilot compares raw longitudes). The exclusion polygons hold
    the zones as drawn (the legs keep ``zone_margin`` from them).
    """
    frame = geo_frame(plan)
    inst = plan.instance
    inclusion: Any = fence_polygon(frame)
    tracks = [
        LineString(flown_path(inst, inst.coords[np.asarray(t, dtype=np.intp)])[0])
        for t in plan.tours
        if len(t) > 1
    ]
    if tracks and not all(inclusion.buffer(1e-6).covers(t) for t in tracks):
        inclusion = shapely.union_all([inclusion, *tracks]).convex_hull.buffer(
            frame.fence_margin if frame.fence_margin is not None else FENCE_MARGIN
        )
    inside = [_few_vertices(p, outward=True) for p in polygons(inclusion)]
    zones = frame.exclusion_geometry()
    outside = []
    if zones is not None:
        local = shapely.transform(zones, frame.from_lonlat)
        outside = [_few_vertices(Polygon(p.exterior), outward=True) for p in polygons(local)]
    return (
        [q for p in inside for q in polygons(to_lonlat_cut(frame, p))],
        [q for p in outside for q in polygons(to_lonlat_cut(frame, p))],
    )


def to_lonlat_cut(frame: GeoFrame, geom: Any) -> Any:
    """A local-metres geometry in lon/lat, cut at the antimeridian (RFC 7946 3.1.9).

    Longitudes are first made continuous around the launch point's, so a geometry
    that crosses 180° is one piece in the projection; its parts east and west of the
    antimeridian are then shifted back into [-180, 180]. Polygon rings are oriented
    counter-clockwise (holes clockwise), as RFC 7946 3.1.6 asks.
    """

    def unwrapped(xy: np.ndarray) -> np.ndarray:
        ll = frame.to_lonlat(xy)
        ll[:, 0] = frame.lon + (ll[:, 0] - frame.lon + 180.0) % 360.0 - 180.0
        return ll

    ll = shapely.transform(geom, unwrapped)
    lo, hi = shapely.bounds(ll)[[0, 2]]
    if lo >= -180.0 and hi <= 180.0:
        return _oriented(ll)
    pieces = []
    for shift in (-360.0, 0.0, 360.0):
        window = shapely.box(-180.0 - shift, -90.0, 180.0 - shift, 90.0)
        part = ll.intersection(window)
        if not part.is_empty:
            pieces.append(affinity.translate(part, xoff=shift))
    return _oriented(shapely.union_all(pieces) if len(pieces) > 1 else pieces[0])


def _oriented(geom: Any) -> Any:
    if isinstance(geom, Polygon):
        return orient(geom, 1.0)
    if isinstance(geom, MultiPolygon):
        return MultiPolygon([orient(p, 1.0) for p in geom.geoms])
    return geom


def oriented(area: Area) -> Area:
    """An area (lon/lat) with RFC 7946 ring orientation."""
    return _oriented(area)


def track_parts(plan: Plan, k: int) -> list[np.ndarray]:
    """UAV ``k``'s flown track (via-points included) in lon/lat, cut at the antimeridian
    into one ``(m, 2)`` array per piece in flight order (one unless it crosses 180°).

    Each crossing gets a point on the antimeridian at the end of one piece (180 or
    -180) and the start of the next, its latitude interpolated linearly.
    """
    frame = geo_frame(plan)
    inst = plan.instance
    path, _ = flown_path(inst, inst.coords[np.asarray(plan.tours[k], dtype=np.intp)])
    ll = frame.to_lonlat(path)
    ll[:, 0] = frame.lon + (ll[:, 0] - frame.lon + 180.0) % 360.0 - 180.0
    parts: list[list[np.ndarray]] = [[ll[0]]]
    for p, q in itertools.pairwise(ll):
        step = q[0] - p[0]
        if step != 0.0:
            first, last = sorted((p[0], q[0]))
            crossings = 180.0 + 360.0 * np.arange(
                math.ceil((first - 180.0) / 360.0), math.floor((last - 180.0) / 360.0) + 1
            )
            for b in crossings[(crossings > first) & (crossings < last)][:: 1 if step > 0 else -1]:
                on = np.array([b, p[1] + (b - p[0]) / step * (q[1] - p[1])])
                parts[-1].append(on)
                parts.append([on])
        parts[-1].append(q)
    out = []
    for piece in parts:
        arr = np.array(piece)
        middle = (arr[:, 0].min() + arr[:, 0].max()) / 2.0
        arr[:, 0] -= 360.0 * math.floor((middle + 180.0) / 360.0)
        out.append(arr)
    return out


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
