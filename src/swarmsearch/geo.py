"""Real geography: search areas in latitude/longitude become instances in local metres.

A geographic instance carries a *frame* (see :class:`GeoFrame`) saying how its local
metres map to WGS 84 latitude/longitude. The local frame is an azimuthal equidistant
projection centred on the launch point: the launch point is ``(0, 0)``, ``x`` points
east and ``y`` north, and distances from the launch point are exact (elsewhere the
scale error is below ``(d / R)^2 / 6``, under one part in a million within 15 km),
with no UTM zone boundaries to worry about. The projection is stored as a PROJ string
so that plans map back to latitude/longitude exactly (:func:`to_lonlat`).

Coordinates follow GeoJSON: ``[longitude, latitude]`` pairs, while the command line
takes the launch point as ``LAT,LON`` like most maps show it.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import math
from collections.abc import Mapping, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any, TypeAlias

import numpy as np
import pyproj
import shapely
from shapely import affinity
from shapely.geometry import LineString, MultiPolygon, Point, Polygon, mapping, shape
from shapely.ops import nearest_points
from shapely.validation import explain_validity

from swarmsearch.airspace import Airspace, flown_path  # noqa: F401 (re-exported)
from swarmsearch.errors import InvalidInstanceError, SwarmSearchError
from swarmsearch.instance import Instance, read_json
from swarmsearch.terrain import Terrain, read_dem

logger = logging.getLogger("swarmsearch")

#: Value of ``frame["type"]`` for frames written by this module.
FRAME_TYPE = "swarmsearch.geo"
#: Version of the frame format.
FRAME_VERSION = 1

#: Longest edge (degrees) of the area before projection: GeoJSON edges are straight in
#: longitude/latitude, so long edges are split before they are projected.
_SEGMENT_DEG = 1e-4

#: Above this many candidate grid cells the waypoint count is estimated, not counted.
_COUNT_LIMIT = 20_000_000

Area: TypeAlias = Polygon | MultiPolygon


# -- the frame ------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class GeoFrame:
    """How an instance's local metres map to latitude/longitude, and the search area.

    Parameters
    ----------
    lat, lon
        The launch point (the source node, local ``(0, 0)``) in WGS 84 degrees.
    altitude
        Flight altitude in metres above the launch point.
    area
        The search area as a GeoJSON Polygon or MultiPolygon geometry (lon/lat).
    exclusions
        No-fly or already-searched zones as a GeoJSON geometry, or ``None``.
    spacing
        Distance between neighbouring waypoints in metres (across track).
    spacing_along
        Distance between neighbouring waypoints along track, if it differs.
    grid_angle
        Bearing of the grid's rows in degrees clockwise from north (0: rows north-south).
    footprint
        The camera footprint ``(across, along)`` in metres on the ground, if known;
        its long axis follows ``grid_angle`` (the UAV holds that heading).
    zone_margin, fence_margin, edge_margin
        Metres kept between legs and zones, between the fence and the area (plus the
        launch), and between waypoints and the area's edge and the zones.
    terrain
        Ground elevations from a DEM (:class:`swarmsearch.terrain.Terrain`'s JSON form):
        with it ``altitude`` is above the ground under each waypoint, else above the
        launch point.
    clearance
        Metres a leg must keep above the ground between waypoints (with a terrain).
    """

    lat: float
    lon: float
    altitude: float
    area: Mapping[str, Any]
    exclusions: Mapping[str, Any] | None = None
    spacing: float | None = None
    spacing_along: float | None = None
    grid_angle: float = 0.0
    footprint: tuple[float, float] | None = None
    zone_margin: float | None = None
    fence_margin: float | None = None
    edge_margin: float | None = None
    terrain: Mapping[str, Any] | None = None
    clearance: float | None = None

    @property
    def crs(self) -> str:
        """The PROJ string of the local azimuthal equidistant frame."""
        return local_crs(self.lat, self.lon)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form stored as ``Instance.frame``."""
        return {
            "type": FRAME_TYPE,
            "version": FRAME_VERSION,
            "crs": self.crs,
            "origin": {"lat": self.lat, "lon": self.lon},
            "altitude": self.altitude,
            "altitude_reference": "launch" if self.terrain is None else "ground",
            "area": dict(self.area),
            "exclusions": None if self.exclusions is None else dict(self.exclusions),
            "spacing": self.spacing,
        } | {
            key: list(value) if isinstance(value, tuple) else value
            for key, value in (
                ("spacing_along", self.spacing_along),
                ("grid_angle", self.grid_angle or None),
                ("footprint", self.footprint),
                ("zone_margin", self.zone_margin),
                ("fence_margin", self.fence_margin),
                ("edge_margin", self.edge_margin),
                ("clearance", self.clearance),
                ("terrain", self.terrain),
            )
            if value is not None
        }

    @classmethod
    def from_dict(cls, data: Any) -> GeoFrame:
        """Read a frame written by :meth:`to_dict`, checking that it is one of ours."""
        if not isinstance(data, Mapping) or data.get("type") != FRAME_TYPE:
            raise InvalidInstanceError(
                "frame: not a geographic frame (make the instance with `swarmsearch area`)"
            )
        if data.get("version") != FRAME_VERSION:
            raise InvalidInstanceError(f"frame: unsupported version {data.get('version')!r}")
        try:
            origin = data["origin"]
            frame = cls(
                lat=float(origin["lat"]),
                lon=float(origin["lon"]),
                altitude=float(data["altitude"]),
                area=data["area"],
                exclusions=data.get("exclusions"),
                spacing=_optional(data, "spacing"),
                spacing_along=_optional(data, "spacing_along"),
                grid_angle=_optional(data, "grid_angle") or 0.0,
                footprint=(
                    None
                    if data.get("footprint") is None
                    else (float(data["footprint"][0]), float(data["footprint"][1]))
                ),
                zone_margin=_optional(data, "zone_margin"),
                fence_margin=_optional(data, "fence_margin"),
                edge_margin=_optional(data, "edge_margin"),
                terrain=data.get("terrain"),
                clearance=_optional(data, "clearance"),
            )
            if frame.terrain is not None:
                frame.terrain_model()  # validates it
            numbers = [frame.lat, frame.lon, frame.altitude, frame.grid_angle]
            numbers += [v for v in (frame.spacing, frame.spacing_along) if v is not None]
            numbers += list(frame.footprint or ())
            numbers += [
                v
                for v in (frame.zone_margin, frame.fence_margin, frame.edge_margin)
                if v is not None
            ]
            if not all(math.isfinite(v) and abs(v) <= 1e7 for v in numbers):
                raise ValueError("a number is not finite or out of range")
        except (KeyError, TypeError, ValueError) as err:
            raise InvalidInstanceError(f"frame: malformed ({err!r})") from None
        if data.get("crs") != frame.crs:
            raise InvalidInstanceError(
                f"frame: crs {data.get('crs')!r} does not match the origin ({frame.crs!r})"
            )
        return frame

    def terrain_model(self) -> Terrain | None:
        """The terrain, if the frame has one."""
        return None if self.terrain is None else Terrain.from_dict(self.terrain)

    def heights(self, xy: np.ndarray) -> np.ndarray:
        """Flight height above the launch point at local points ``(m, 2)``: the altitude,
        plus the ground under the point less the launch's with a terrain."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        terrain = self.terrain_model()
        if terrain is None:
            return np.full(len(xy), self.altitude)
        return self.altitude + (terrain.ground(xy) - terrain.launch)

    def to_lonlat(self, xy: np.ndarray) -> np.ndarray:
        """Local metres ``(m, 2)`` to ``(m, 2)`` longitude/latitude degrees."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        lon, lat = _transformers(self.lat, self.lon)[1].transform(xy[:, 0], xy[:, 1])
        return np.column_stack([lon, lat])

    def from_lonlat(self, lonlat: np.ndarray) -> np.ndarray:
        """Longitude/latitude degrees ``(m, 2)`` to ``(m, 2)`` local metres."""
        ll = np.asarray(lonlat, dtype=np.float64).reshape(-1, 2)
        x, y = _transformers(self.lat, self.lon)[0].transform(ll[:, 0], ll[:, 1])
        return np.column_stack([x, y])

    def area_geometry(self) -> Area:
        """The search area as a shapely geometry in longitude/latitude."""
        return _as_area(shape(self.area), "frame area")

    def exclusion_geometry(self) -> Area | None:
        """The exclusion zones as a shapely geometry in longitude/latitude, if any."""
        return None if self.exclusions is None else _as_area(shape(self.exclusions), "frame")


def _optional(data: Mapping[str, Any], key: str) -> float | None:
    value = data.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{key} must be a number")
    return float(value)


def local_crs(lat: float, lon: float) -> str:
    """PROJ string of the azimuthal equidistant frame centred on ``(lat, lon)``."""
    return (
        f"+proj=aeqd +lat_0={lat!r} +lon_0={lon!r} +x_0=0 +y_0=0 "
        "+datum=WGS84 +units=m +no_defs +type=crs"
    )


@lru_cache(maxsize=64)
def _transformers(lat: float, lon: float) -> tuple[pyproj.Transformer, pyproj.Transformer]:
    """Forward (lon/lat to metres) and inverse transformers for a launch point."""
    local = pyproj.CRS.from_proj4(local_crs(lat, lon))
    forward = pyproj.Transformer.from_crs("EPSG:4326", local, always_xy=True)
    inverse = pyproj.Transformer.from_crs(local, "EPSG:4326", always_xy=True)
    return forward, inverse


def frame_of(instance: Instance) -> GeoFrame:
    """The geographic frame of an instance.

    Raises
    ------
    SwarmSearchError
        If the instance has no (valid) geographic frame.
    """
    if instance.frame is None:
        raise SwarmSearchError(
            "the instance has no geographic frame (local metres only): make it from a "
            "search area with `swarmsearch area`"
        )
    return GeoFrame.from_dict(instance.frame)


def to_lonlat(instance: Instance, nodes: Sequence[int] | np.ndarray | None = None) -> np.ndarray:
    """Longitude/latitude of nodes (default all) of a geographic instance, shape ``(m, 2)``.

    Examples
    --------
    >>> area = {"type": "Polygon", "coordinates": [[[8.54, 47.37], [8.55, 47.37],
    ...         [8.55, 47.38], [8.54, 47.38], [8.54, 47.37]]]}
    >>> inst = area_instance(parse_area(area), (47.37, 8.54), [600.0], spacing=200.0)
    >>> to_lonlat(inst, [inst.source]).round(6).tolist()
    [[8.54, 47.37]]
    """
    frame = frame_of(instance)
    idx = np.arange(instance.n) if nodes is None else np.asarray(nodes, dtype=np.intp)
    return frame.to_lonlat(instance.coords[idx])


def from_lonlat(instance: Instance, lonlat: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
    """Local metres of longitude/latitude points in a geographic instance's frame."""
    return frame_of(instance).from_lonlat(np.asarray(lonlat, dtype=np.float64))


# -- legs across exclusion zones ------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Crossing:
    """A straight leg of UAV ``uav`` (0-based) from node ``a`` to node ``b`` that flies
    ``metres`` through the exclusion zones; ``a == -1`` is the UAV's own position."""

    uav: int
    a: int
    b: int
    metres: float


#: Legs inside the exclusion zones for less than this (metres) graze a boundary only.
CROSSING_TOLERANCE = 0.5


def crossings(
    instance: Instance,
    routes: Mapping[int, Sequence[int]],
    origins: Mapping[int, tuple[float, float]] | None = None,
) -> list[Crossing]:
    """The legs of ``routes`` (UAV -> nodes in flight order) through the exclusion zones.

    The area builder keeps waypoints out of the zones; with an airspace
    (:attr:`Instance.airspace`) every blocked leg is flown along its route
    (:meth:`Instance.leg_route`), and the check follows that route, so it finds
    nothing unless the airspace itself lets a leg through a zone. Without one, tours
    join waypoints by straight legs, which may cut across a zone. With ``origins[k]``
    (local metres) UAV ``k`` first flies from there to its route's first node (a C2
    replan). Computed in the instance's local metres, the zones projected there. Empty
    for an instance without a geographic frame or without zones.
    """
    if instance.frame is None:
        return []
    frame = frame_of(instance)
    excluded = frame.exclusion_geometry()
    if excluded is None:
        return []
    zones = shapely.transform(excluded, frame.from_lonlat)
    coords = instance.coords
    legs, ends = [], []
    for k, route in routes.items():
        stops = [(-1, origins[k])] if origins and k in origins else []
        stops += [(v, tuple(coords[v])) for v in route]
        for (a, pa), (b, pb) in itertools.pairwise(stops):
            legs.append((k, a, b))
            ends.append(LineString([pa, *instance.leg_route(pa, pb), pb]))
    if not legs:
        return []
    inside = shapely.length(shapely.intersection(np.array(ends, dtype=object), zones))
    return [
        Crossing(k, a, b, float(m)) for (k, a, b), m in zip(legs, inside) if m > CROSSING_TOLERANCE
    ]


def describe_crossings(found: Sequence[Crossing], shown: int = 3, number_from: int = 1) -> str:
    """One line about ``found``, worst legs first.

    UAVs are numbered from ``number_from``: 1 as in the mission file names, 0 as in the
    C2 server.
    """
    worst = sorted(found, key=lambda c: -c.metres)[:shown]
    legs = ", ".join(
        f"UAV {c.uav + number_from} {'position' if c.a < 0 else c.a}->{c.b} ({c.metres:.0f} m)"
        for c in worst
    )
    more = f" and {len(found) - shown} more" if len(found) > shown else ""
    return (
        f"{len(found)} leg(s) fly through an exclusion zone: {legs}{more}; the zones keep "
        "waypoints out, not the straight legs between them: check before flying"
    )


# -- reading GeoJSON ------------------------------------------------------------------------
def read_area(path: str | Path, label: str = "area") -> Area:
    """Read a GeoJSON file holding Polygons/MultiPolygons (Feature, collection or geometry).

    Raises
    ------
    SwarmSearchError
        On malformed JSON or GeoJSON, unclosed or self-intersecting rings, or
        coordinates that are out of range or look swapped.
    """
    path = Path(path)
    try:
        return parse_area(read_json(path), label)
    except SwarmSearchError as err:
        raise SwarmSearchError(f"{path}: {err}") from None


def parse_area(data: Any, label: str = "area") -> Area:
    """Parse GeoJSON data (already loaded from JSON) into one (Multi)Polygon in lon/lat."""
    geometries = _geometries(data, label)
    if not geometries:
        raise SwarmSearchError(f"{label}: no Polygon or MultiPolygon found")
    parts: list[Polygon] = []
    for where, geometry in geometries:
        _check_rings(geometry, where)
        try:
            geom = shape(geometry)
        except (ValueError, TypeError, AttributeError, IndexError) as err:
            raise SwarmSearchError(f"{where}: malformed geometry ({err})") from None
        if not geom.is_valid:
            raise SwarmSearchError(f"{where}: invalid polygon: {explain_validity(geom)}")
        parts.extend(geom.geoms if isinstance(geom, MultiPolygon) else [geom])
    if len(parts) == 1:
        return parts[0]
    merged = shapely.union_all(parts)
    return _as_area(merged, label)


def _geometries(data: Any, label: str) -> list[tuple[str, Mapping[str, Any]]]:
    """The Polygon/MultiPolygon geometries of a GeoJSON object, each with a location."""
    if not isinstance(data, Mapping) or not isinstance(data.get("type"), str):
        raise SwarmSearchError(f"{label}: not a GeoJSON object (no 'type')")
    kind = data["type"]
    if kind == "FeatureCollection":
        features = data.get("features")
        if not isinstance(features, list):
            raise SwarmSearchError(f"{label}: FeatureCollection without a 'features' list")
        out = []
        for i, feature in enumerate(features):
            out.extend(_geometries(feature, f"{label} feature {i}"))
        return out
    if kind == "Feature":
        geometry = data.get("geometry")
        if geometry is None:
            return []
        return _geometries(geometry, label)
    if kind == "GeometryCollection":
        out = []
        for i, geometry in enumerate(data.get("geometries") or []):
            out.extend(_geometries(geometry, f"{label} geometry {i}"))
        return out
    if kind in ("Polygon", "MultiPolygon"):
        return [(label, data)]
    if kind in ("Point", "MultiPoint", "LineString", "MultiLineString"):
        logger.info("%s: ignoring a %s (only polygons define an area)", label, kind)
        return []
    raise SwarmSearchError(f"{label}: unknown GeoJSON type {kind!r}")


def _check_rings(geometry: Mapping[str, Any], where: str) -> None:
    """Check every ring's structure, closure and coordinate ranges before shapely."""
    coords = geometry.get("coordinates")
    polygons = [coords] if geometry["type"] == "Polygon" else coords
    if not isinstance(polygons, list):
        raise SwarmSearchError(f"{where}: 'coordinates' must be a list")
    for p, rings in enumerate(polygons):
        if not isinstance(rings, list) or not rings:
            raise SwarmSearchError(f"{where}: polygon {p} has no rings")
        for r, ring in enumerate(rings):
            name = f"{where}: polygon {p} ring {r}" if len(polygons) > 1 else f"{where}: ring {r}"
            if not isinstance(ring, list) or len(ring) < 4:
                raise SwarmSearchError(f"{name}: a ring needs at least 4 positions")
            for i, pos in enumerate(ring):
                _check_position(pos, f"{name} position {i}")
            if list(ring[0][:2]) != list(ring[-1][:2]):
                raise SwarmSearchError(
                    f"{name}: the ring does not close (first position {ring[0][:2]} "
                    f"!= last {ring[-1][:2]}); GeoJSON rings must repeat the first position"
                )


def _check_position(pos: Any, where: str) -> None:
    if (
        not isinstance(pos, list)
        or len(pos) < 2
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in pos)
    ):
        raise SwarmSearchError(f"{where}: must be [longitude, latitude], got {pos!r}")
    lon, lat = float(pos[0]), float(pos[1])
    if not (math.isfinite(lon) and math.isfinite(lat)):
        raise SwarmSearchError(f"{where}: coordinates must be finite")
    if abs(lat) > 90:
        hint = (
            " - the coordinates look swapped: GeoJSON positions are [longitude, latitude]"
            if abs(lon) <= 90
            else ""
        )
        raise SwarmSearchError(f"{where}: latitude {lat} is outside [-90, 90]{hint}")
    if abs(lon) > 180:
        raise SwarmSearchError(f"{where}: longitude {lon} is outside [-180, 180]")


def _as_area(geom: Any, label: str) -> Area:
    if isinstance(geom, (Polygon, MultiPolygon)):
        return geom
    polys = [g for g in getattr(geom, "geoms", []) if isinstance(g, Polygon)]
    if not polys:
        raise SwarmSearchError(f"{label}: not a polygon area ({geom.geom_type})")
    return MultiPolygon(polys)


# -- launch point -------------------------------------------------------------------------------
def parse_latlon(text: str) -> tuple[float, float]:
    """Parse ``"LAT,LON"`` into ``(lat, lon)`` degrees.

    Examples
    --------
    >>> parse_latlon("47.37, 8.54")
    (47.37, 8.54)
    """
    parts = text.replace(";", ",").split(",")
    try:
        lat, lon = (float(p) for p in parts)
    except ValueError:
        raise SwarmSearchError(
            f"launch point {text!r}: expected LAT,LON in degrees, e.g. 47.3769,8.5417"
        ) from None
    if not (math.isfinite(lat) and math.isfinite(lon)):
        raise SwarmSearchError(f"launch point {text!r}: coordinates must be finite")
    return lat, lon


def _check_launch(lat: float, lon: float) -> None:
    if abs(lat) > 90:
        hint = (
            f" - it looks like LON,LAT: give the launch point as {lon:g},{lat:g}"
            if abs(lon) <= 90
            else ""
        )
        raise SwarmSearchError(f"launch point: latitude {lat:g} is outside [-90, 90]{hint}")
    if abs(lon) > 180:
        raise SwarmSearchError(f"launch point: longitude {lon:g} is outside [-180, 180]")


def _project(area: Area, lat: float, lon: float) -> Area:
    """The area in the local frame of ``(lat, lon)``, its edges split before projection."""
    forward = _transformers(lat, lon)[0]

    def apply(ll: np.ndarray) -> np.ndarray:
        x, y = forward.transform(ll[:, 0], ll[:, 1])
        return np.column_stack([x, y])

    out = shapely.transform(shapely.segmentize(area, _SEGMENT_DEG), apply)
    return _as_area(out.buffer(0) if not out.is_valid else out, "area")


def launch_distance(area: Area, lat: float, lon: float) -> float:
    """Distance in metres from ``(lat, lon)`` to the area (0 inside it)."""
    return float(_project(area, lat, lon).distance(Point(0.0, 0.0)))


def _check_launch_near(area: Area, lat: float, lon: float, max_distance: float) -> float:
    distance = launch_distance(area, lat, lon)
    if distance <= max_distance:
        return distance
    swapped = abs(lon) <= 90 and launch_distance(area, lon, lat) <= max_distance
    if swapped:
        raise SwarmSearchError(
            f"launch point {lat:g},{lon:g} is {distance / 1000:.1f} km from the search area, "
            f"but {lon:g},{lat:g} is near it: the latitude and longitude look swapped "
            "(the launch point is LAT,LON; GeoJSON positions are [longitude, latitude])"
        )
    raise SwarmSearchError(
        f"launch point {lat:g},{lon:g} is {distance / 1000:.2f} km from the search area "
        f"(limit {max_distance / 1000:g} km; raise it with --max-launch-distance)"
    )


# -- the waypoint grid ---------------------------------------------------------------------
def camera_spacing(altitude: float, hfov: float, overlap: float) -> float:
    """Waypoint spacing from a camera footprint.

    The footprint width is ``2 * altitude * tan(hfov / 2)`` and neighbouring footprints
    overlap by ``overlap`` percent.

    Examples
    --------
    >>> round(camera_spacing(50.0, 90.0, 20.0), 6)
    80.0
    """
    if not altitude > 0:
        raise SwarmSearchError(f"altitude: must be positive, got {altitude}")
    if not 0 < hfov < 180:
        raise SwarmSearchError(f"hfov: must be between 0 and 180 degrees, got {hfov}")
    if not 0 <= overlap < 100:
        raise SwarmSearchError(f"overlap: must be in [0, 100) percent, got {overlap}")
    footprint = 2.0 * altitude * math.tan(math.radians(hfov) / 2.0)
    return footprint * (1.0 - overlap / 100.0)


def camera_footprint(altitude: float, hfov: float, vfov: float) -> tuple[float, float]:
    """The ground footprint ``(across, along)`` in metres of a nadir camera.

    ``across = 2 altitude tan(hfov / 2)`` (the image width, across track) and
    ``along = 2 altitude tan(vfov / 2)`` (the image height, along track).

    Examples
    --------
    >>> [round(v, 3) for v in camera_footprint(40.0, 90.0, 73.74)]
    [80.0, 60.0]
    """
    if not altitude > 0:
        raise SwarmSearchError(f"altitude: must be positive, got {altitude}")
    for label, fov in (("hfov", hfov), ("vfov", vfov)):
        if not 0 < fov < 180:
            raise SwarmSearchError(f"{label}: must be between 0 and 180 degrees, got {fov}")
    return (
        2.0 * altitude * math.tan(math.radians(hfov) / 2.0),
        2.0 * altitude * math.tan(math.radians(vfov) / 2.0),
    )


def vfov_from_sensor(hfov: float, width: float, height: float) -> float:
    """The vertical field of view (degrees) of a sensor ``width x height`` with ``hfov``.

    Examples
    --------
    >>> round(vfov_from_sensor(84.0, 4, 3), 2)
    68.06
    """
    if not (width > 0 and height > 0 and math.isfinite(width) and math.isfinite(height)):
        raise SwarmSearchError(f"sensor: width and height must be positive, got {width}x{height}")
    half = math.tan(math.radians(hfov) / 2.0) * height / width
    return math.degrees(2.0 * math.atan(half))


def _axis(lo: float, hi: float, spacing: float) -> np.ndarray:
    """Grid positions ``spacing`` apart, centred on ``[lo, hi]``."""
    count = math.floor((hi - lo) / spacing) + 1
    return (lo + hi) / 2.0 + (np.arange(count) - (count - 1) / 2.0) * spacing


def _grid_frame(angle: float) -> list[float]:
    """The rotation (shapely's affine order) from local ``(x, y)`` to grid axes ``(v, u)``.

    ``u = x sin(angle) + y cos(angle)`` runs along the rows (bearing ``angle``, degrees
    clockwise from north) and ``v = x cos(angle) - y sin(angle)`` across them; at 0
    ``(v, u) = (x, y)``. :func:`_to_grid` with ``inverse`` maps grid points back.
    """
    t = math.radians(angle)
    c, sn = math.cos(t), math.sin(t)
    return [c, -sn, sn, c, 0.0, 0.0] if angle else [1.0, 0.0, 0.0, 1.0, 0.0, 0.0]


def _to_grid(xy: np.ndarray, angle: float, inverse: bool = False) -> np.ndarray:
    """Points to grid axes (as :func:`_grid_frame`), or back with ``inverse``."""
    t = math.radians(angle)
    c, sn = math.cos(t), math.sin(t)
    if not angle:
        return xy
    x, y = xy[:, 0], xy[:, 1]
    if inverse:
        return np.column_stack([c * x + sn * y, -sn * x + c * y])
    return np.column_stack([c * x - sn * y, sn * x + c * y])


def _cell_count(region: Area, spacing: float, along: float | None = None) -> int:
    minx, miny, maxx, maxy = region.bounds
    return (int((maxx - minx) // spacing) + 1) * (int((maxy - miny) // (along or spacing)) + 1)


def grid_points(
    region: Area, spacing: float, along: float | None = None, angle: float = 0.0
) -> np.ndarray:
    """Points of a rectangular grid strictly inside ``region``, shape ``(m, 2)``.

    Rows run along bearing ``angle`` (degrees clockwise from north) ``along`` metres
    apart within a row (default ``spacing``), rows ``spacing`` metres apart.
    """
    turned = affinity.affine_transform(region, _grid_frame(angle)) if angle else region
    minx, miny, maxx, maxy = turned.bounds
    xs, ys = np.meshgrid(_axis(minx, maxx, spacing), _axis(miny, maxy, along or spacing))
    x, y = xs.ravel(), ys.ravel()
    inside = shapely.contains_xy(turned, x, y)
    return _to_grid(np.column_stack([x[inside], y[inside]]), angle, inverse=True)


def _count(
    region: Area, spacing: float, along: float | None = None, angle: float = 0.0
) -> tuple[int, bool]:
    """Number of grid points in ``region`` and whether it is exact (else estimated)."""
    if _cell_count(region, spacing, along) > _COUNT_LIMIT:
        return int(region.area / (spacing * (along or spacing))), False
    return len(grid_points(region, spacing, along, angle)), True


def _suggest_spacing(region: Area, spacing: float, max_waypoints: int) -> float:
    """A spacing (rounded up to 0.1 m) giving at most ``max_waypoints`` points."""
    guess = max(spacing, math.sqrt(region.area / max_waypoints))
    for _ in range(50):
        guess = math.ceil(guess * 10.0) / 10.0
        if _count(region, guess)[0] <= max_waypoints:
            return guess
        guess *= 1.03
    return guess


def _cells(points: np.ndarray, spacing: float, along: float, angle: float) -> np.ndarray:
    """The grid cells (``spacing`` across by ``along``) centred on ``points``."""
    return footprints(points, (spacing, along), angle)


def cover_points(
    allowed: Area, searchable: Area, spacing: float, along: float | None, angle: float
) -> np.ndarray:
    """Waypoints of a grid that covers ``searchable`` up to its edges.

    Every grid cell that meets ``searchable`` gets a waypoint: its centre if that lies in
    ``allowed`` (the area less the margins), else the point of ``allowed`` nearest to
    it; waypoints closer than a third of the spacing to an earlier one are dropped.
    """
    along = along or spacing
    reach = searchable.buffer(math.hypot(spacing, along) / 2.0)
    points = grid_points(reach, spacing, along, angle)
    if len(points) == 0:
        return points
    meets = shapely.intersects(_cells(points, spacing, along, angle), searchable)
    points = points[meets]
    inside = shapely.contains_xy(allowed, points[:, 0], points[:, 1])
    outer = points[~inside]
    if len(outer):
        ends = shapely.get_coordinates(
            shapely.shortest_line(allowed, shapely.points(outer))
        ).reshape(-1, 2, 2)[:, 0]
        points = np.vstack([points[inside], ends])
    keep: list[int] = []
    tree_pts = points
    close = min(spacing, along) / 3.0
    for i in np.argsort(~np.r_[inside[inside], np.zeros(len(outer), dtype=bool)], kind="stable"):
        if keep and np.min(np.hypot(*(tree_pts[keep] - tree_pts[i]).T)) < close:
            continue
        keep.append(int(i))
    return tree_pts[sorted(keep)]


def best_grid_angle(
    region: Area, spacing: float, along: float | None = None, searchable: Area | None = None
) -> float:
    """The grid bearing (whole degrees, 0-179) with the fewest waypoints.

    Without ``searchable``: the fewest grid points in ``region``; with it: the fewest
    grid cells meeting ``searchable`` (what :func:`cover_points` places). Ties go to
    the smallest angle, so the choice is deterministic.
    """
    along = along or spacing

    def count(a: float) -> int:
        if searchable is None:
            return len(grid_points(region, spacing, along, a))
        reach = searchable.buffer(math.hypot(spacing, along) / 2.0)
        pts = grid_points(reach, spacing, along, a)
        return int(np.count_nonzero(shapely.intersects(_cells(pts, spacing, along, a), searchable)))

    counts = [count(float(a)) for a in range(0, 180, 5)]
    coarse = 5 * int(np.argmin(counts))
    fine = [(count(float(a % 180)), a % 180) for a in range(coarse - 3, coarse + 4)]
    return float(min(fine)[1])


def footprints(points: np.ndarray, footprint: tuple[float, float], angle: float) -> np.ndarray:
    """The footprint rectangles (local metres) of a nadir camera at ``points``.

    ``footprint`` is ``(across, along)``; the along side follows bearing ``angle``.
    """
    across, along = footprint
    t = math.radians(angle)
    u = np.array([math.sin(t), math.cos(t)]) * along / 2.0  # along the rows
    v = np.array([math.cos(t), -math.sin(t)]) * across / 2.0
    corners = np.stack([u + v, -u + v, -u - v, u - v, u + v])
    rings = np.asarray(points, dtype=np.float64)[:, None, :] + corners[None, :, :]
    return shapely.polygons(rings)


def flight_base(local: Area, launch: tuple[float, float] = (0.0, 0.0)) -> Polygon | MultiPolygon:
    """Where a search may fly before margins: each part of the search area joined to
    the launch point by its convex hull with it (local metres).

    The fence and the flight region are this grown by a margin. Hulls fill bays and
    holes (a leg may cross them, as a straight leg would); keep a UAV out of a bay or
    hole with an exclusion zone.
    """
    home = Point(launch)
    return shapely.union_all(
        [Polygon(p.exterior).union(home).convex_hull for p in _polygons(local)]
    )


def fence_polygon(frame: GeoFrame, margin: float | None = None) -> Polygon | MultiPolygon:
    """The inclusion geofence in local metres: :func:`flight_base` grown by ``margin``
    (default the frame's ``fence_margin``, else :data:`FENCE_MARGIN`)."""
    if margin is None:
        margin = FENCE_MARGIN if frame.fence_margin is None else frame.fence_margin
    local = _project(frame.area_geometry(), frame.lat, frame.lon)
    return flight_base(local).buffer(margin)


def flight_region(base: Area, fence_margin: float) -> Area:
    """Where routed legs may fly: ``base`` grown by half the fence margin, simplified.

    The simplification (Douglas-Peucker, tolerance ``tol``) moves the boundary by at
    most ``tol``, so the region is grown by ``margin / 2 - tol`` first: it stays
    inside ``base`` grown by ``margin / 2``, half the fence margin inside the fence.
    """
    half = fence_margin / 2.0
    tol = min(2.0, half / 4.0) if half > 0 else 0.0
    grown = base.buffer(half - tol, quad_segs=4) if half - tol > 0 else base
    out = grown.simplify(tol) if tol > 0 else grown
    return _as_area(out if out.is_valid else out.buffer(0), "flight region")


def _polygons(geom: Any) -> list[Polygon]:
    if geom.is_empty:
        return []
    if isinstance(geom, Polygon):
        return [geom]
    return [g for g in getattr(geom, "geoms", []) if isinstance(g, Polygon) and not g.is_empty]


#: Default margins in metres (the CLI's defaults).
ZONE_MARGIN = 20.0
FENCE_MARGIN = 30.0
MIN_EDGE_MARGIN = 5.0
#: Largest margin accepted (metres).
_MAX_MARGIN = 10_000.0
#: Rounds of filling footprint gaps with extra waypoints.
_FILL_ROUNDS = 4


def _check_margin(value: float, label: str) -> float:
    if not (math.isfinite(value) and 0 <= value <= _MAX_MARGIN):
        raise SwarmSearchError(f"{label}: must be between 0 and {_MAX_MARGIN:g} m, got {value}")
    return float(value)


def _fill_gaps(
    points: np.ndarray,
    searchable: Area,
    allowed: Area,
    footprint: tuple[float, float],
    angle: float,
) -> np.ndarray:
    """``points`` plus waypoints where their footprints leave gaps in ``searchable``.

    A gap (a piece of ``searchable`` no footprint covers, larger than 0.1 % of a
    footprint) gets a waypoint at the point of ``allowed`` nearest to it, as long as
    that point is new (more than 1 m from every waypoint).
    """
    cell = footprint[0] * footprint[1]
    for _ in range(_FILL_ROUNDS):
        seen = shapely.union_all(footprints(points, footprint, angle)) if len(points) else None
        gaps = searchable if seen is None else searchable.difference(seen)
        pieces = [g for g in _polygons(gaps) if g.area > 1e-3 * cell]
        if not pieces:
            break
        extra: list[np.ndarray] = []
        for piece in pieces:
            target = piece.representative_point()
            spot = nearest_points(allowed, target)[0] if not allowed.contains(target) else target
            xy = np.array([spot.x, spot.y])
            if (allowed.contains(spot) or allowed.boundary.distance(spot) < 1e-6) and (
                not len(points) or np.min(np.hypot(*(points - xy).T)) > 1.0
            ):
                if not extra or np.min(np.hypot(*(np.array(extra) - xy).T)) > 1.0:
                    extra.append(xy)
        if not extra:
            break
        points = np.vstack([points, np.array(extra)]) if len(points) else np.array(extra)
    return points


def area_instance(
    area: Area,
    launch: tuple[float, float],
    budgets: Sequence[float],
    *,
    spacing: float,
    altitude: float = 40.0,
    speed: float = 10.0,
    exclusions: Area | None = None,
    max_waypoints: int = 5000,
    max_launch_distance: float = 5000.0,
    name: str = "",
    meta: Mapping[str, Any] | None = None,
    spacing_along: float | None = None,
    footprint: tuple[float, float] | None = None,
    grid_angle: float | str = 0.0,
    zone_margin: float = ZONE_MARGIN,
    fence_margin: float = FENCE_MARGIN,
    edge_margin: float | None = None,
    dem: str | Path | None = None,
    clearance: float = 20.0,
) -> Instance:
    """A geographic instance: a waypoint grid over a search area, launched from a point.

    Parameters
    ----------
    area
        Search area in longitude/latitude (holes respected).
    launch
        Launch point ``(lat, lon)``; it becomes the source node 0 at local ``(0, 0)``.
    budgets
        Flight-time budget of each UAV in seconds.
    spacing
        Grid spacing in metres (between rows, across track).
    altitude
        Flight altitude in metres above the launch point (stored in the frame).
    speed
        Cruise speed in m/s.
    exclusions
        No-fly zones: no waypoint inside them or within ``edge_margin``, and no leg
        within ``zone_margin`` of them (legs are routed around, see
        :mod:`swarmsearch.airspace`).
    max_waypoints
        Refuse grids with more waypoints than this (the message suggests a spacing).
    max_launch_distance
        Refuse launch points further than this many metres from the area.
    name, meta
        Passed to the :class:`Instance`.
    spacing_along
        Spacing within a row (along track), default ``spacing``.
    footprint
        Camera footprint ``(across, along)`` in metres, if known: gaps it leaves in
        the searchable area (the area less the buffered zones) get extra waypoints.
    grid_angle
        Bearing of the rows in degrees clockwise from north, or ``"auto"`` for the
        bearing with the fewest waypoints.
    zone_margin
        Metres every leg keeps from the exclusion zones.
    fence_margin
        Metres between the search area (plus the launch) and the geofence; legs stay
        inside the flight region, half of it from the area.
    edge_margin
        Metres between waypoints and the area's edges and the zones (default half the
        footprint's smaller side, at least 5 m; 5 m without a footprint).
    dem
        A GeoTIFF elevation model (any CRS): ``altitude`` is then above the ground
        under each waypoint (:mod:`swarmsearch.terrain`); it must cover the fence.
    clearance
        Metres legs must keep above the ground between waypoints (with a ``dem``).

    Raises
    ------
    SwarmSearchError
        For a launch point that is out of range, swapped, too far or inside (or within
        ``zone_margin`` of) a zone, a spacing that gives too many or no waypoints,
        margins that leave no searchable area, or waypoints no route reaches.
    """
    lat, lon = float(launch[0]), float(launch[1])
    _check_launch(lat, lon)
    for label, value in (("spacing", spacing), ("spacing along track", spacing_along)):
        if value is not None and (not value > 0 or not math.isfinite(value)):
            raise SwarmSearchError(f"{label}: must be a positive number of metres, got {value}")
    if not altitude > 0:
        raise SwarmSearchError(f"altitude: must be positive, got {altitude}")
    along = spacing if spacing_along is None else float(spacing_along)
    if footprint is not None and not all(v > 0 and math.isfinite(v) for v in footprint):
        raise SwarmSearchError(f"footprint: must be positive metres, got {footprint}")
    foot = (float(spacing), along) if footprint is None else footprint
    zone_margin = _check_margin(zone_margin, "zone margin")
    fence_margin = _check_margin(fence_margin, "fence margin")
    if edge_margin is None:
        edge = MIN_EDGE_MARGIN if footprint is None else max(MIN_EDGE_MARGIN, min(foot) / 2.0)
    else:
        edge = edge_margin
    edge = _check_margin(edge, "edge margin")
    distance = _check_launch_near(area, lat, lon, max_launch_distance)
    local = _project(area, lat, lon)
    zones_local = None if exclusions is None else _project(exclusions, lat, lon)
    if zones_local is not None:
        if local.difference(zones_local).is_empty:
            raise SwarmSearchError("the exclusion zones cover the whole search area")
        gap = zones_local.distance(Point(0.0, 0.0))
        if gap <= zone_margin:
            where = (
                "inside an exclusion zone" if gap == 0 else f"{gap:.1f} m from an exclusion zone"
            )
            raise SwarmSearchError(
                f"the launch point is {where}; it must be more than --zone-margin "
                f"{zone_margin:g} m away: move the launch point or the zone"
            )
    base = flight_base(local)
    region = flight_region(base, fence_margin)
    # Zones come projected with edges split every ~10 m: simplify them (by at most
    # 0.5 m, added to the margin) so that the visibility graph stays small.
    simple = None if zones_local is None else zones_local.simplify(0.5)
    airspace = Airspace.build(simple, zone_margin + (0.5 if simple is not None else 0.0), region)
    airspace = dataclasses.replace(airspace, margin=zone_margin)
    # Buffers round corners with chords inside the circle (16 per quarter): grow the
    # distance so that even the chords keep the margin.
    reach = edge / math.cos(math.pi / 64.0)
    keep_out: Any = local.buffer(-reach) if edge > 0 else local
    if zones_local is not None:
        keep_out = keep_out.difference(zones_local.buffer(reach))
    if airspace.zones:
        keep_out = keep_out.difference(shapely.union_all(airspace.zones).buffer(0.01))
    if keep_out.is_empty or keep_out.area <= 0:
        raise SwarmSearchError(
            f"the margins leave no searchable area (--edge-margin {edge:g} m from the area's "
            f"edges and the zones, --zone-margin {zone_margin:g} m from the zones)"
        )
    allowed = _as_area(keep_out, "area minus margins")
    searchable: Any = local
    if airspace.zones:
        searchable = local.difference(shapely.union_all(airspace.zones))
    if grid_angle == "auto":
        angle = best_grid_angle(allowed, spacing, along, searchable if footprint else None)
    else:
        angle = float(grid_angle)
    if not math.isfinite(angle):
        raise SwarmSearchError(f"grid angle: must be finite, got {grid_angle}")
    angle %= 180.0
    count, exact = _count(allowed, spacing, along, angle)
    if count > max_waypoints:
        better = _suggest_spacing(allowed, spacing, max_waypoints)
        raise SwarmSearchError(
            f"spacing {spacing:g} m would make {'' if exact else 'about '}{count} waypoints "
            f"over {allowed.area / 1e6:.3f} km², more than --max-waypoints {max_waypoints}; "
            f"use a spacing of at least {better:g} m (or raise --max-waypoints)"
        )
    if footprint is not None:
        points = cover_points(allowed, searchable, spacing, along, angle)
    else:
        points = grid_points(allowed, spacing, along, angle)
    if len(points) == 0:
        raise SwarmSearchError(
            f"spacing {spacing:g} m leaves no waypoint inside the search area "
            f"({allowed.area:.0f} m² after the margins); use a smaller spacing"
        )
    if footprint is not None:
        points = _fill_gaps(points, searchable, allowed, footprint, angle)
    if len(points) > max_waypoints:
        raise SwarmSearchError(
            f"spacing {spacing:g} m needs {len(points)} waypoints to cover the area, more "
            f"than --max-waypoints {max_waypoints}; use a larger spacing (or raise it)"
        )
    terrain = None
    if dem is not None:
        clearance = _check_margin(clearance, "clearance")
        bounds = base.buffer(fence_margin).bounds
        inverse = _transformers(lat, lon)[1]

        def back(xy: np.ndarray) -> np.ndarray:
            return np.column_stack(inverse.transform(xy[:, 0], xy[:, 1]))

        terrain = read_dem(dem, back, bounds).to_dict()
    frame = GeoFrame(
        lat=lat,
        lon=lon,
        altitude=float(altitude),
        terrain=terrain,
        clearance=None if dem is None else clearance,
        area=mapping(area),
        exclusions=None if exclusions is None else mapping(exclusions),
        spacing=float(spacing),
        spacing_along=None if spacing_along is None else along,
        grid_angle=angle,
        footprint=footprint,
        zone_margin=zone_margin,
        fence_margin=fence_margin,
        edge_margin=edge,
    )
    logger.info(
        "area %.3f km², %d waypoints %g m apart, launch %.0f m from the area",
        allowed.area / 1e6,
        len(points),
        spacing,
        distance,
    )
    inst = Instance(
        coords=np.vstack([[0.0, 0.0], points]),
        source=0,
        speed=speed,
        budgets=budgets,
        name=name,
        frame=_json_ready(frame.to_dict()),
        meta=meta,
        airspace=airspace,
    )
    _check_reachable(inst, frame)
    return inst


def _check_reachable(inst: Instance, frame: GeoFrame) -> None:
    """Refuse waypoints that no route from the launch point reaches."""
    times = inst.leg_times(inst.coords[inst.source], inst.coords, 0)
    lost = np.flatnonzero(~np.isfinite(times))
    if len(lost):
        lon, lat = frame.to_lonlat(inst.coords[lost[:1]])[0]
        raise SwarmSearchError(
            f"{len(lost)} waypoint(s) cannot be reached from the launch point without "
            f"crossing an exclusion zone (or its --zone-margin) or leaving the flight "
            f"region (the first at {lat:.6f},{lon:.6f}); the zones cut the area apart: "
            "shrink --zone-margin, or split the area and launch in each part"
        )


def _json_ready(value: Any) -> Any:
    """Tuples (from shapely's ``mapping``) to lists, so frames compare equal after JSON."""
    if isinstance(value, Mapping):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    return value
