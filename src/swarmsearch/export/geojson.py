"""GeoJSON (RFC 7946) for GIS tools: one FeatureCollection with the search area, the
exclusion zones, the geofence, the launch point, every waypoint and one track per UAV.

Every feature has a ``role`` property (``area``, ``exclusion``, ``fence``,
``fence-exclusion``, ``launch``, ``waypoint``, ``tour``); waypoints carry their ``node``
and the ``uav`` (from 1) that visits them (``null`` if none), tours their ``uav``,
``nodes``, the number of ``via_points`` (routed legs) and times. A track is the flown
path, via-points included, a ``LineString`` or, where it crosses the antimeridian, a
``MultiLineString`` cut there (RFC 7946 3.1.9); rings are counter-clockwise (holes
clockwise, 3.1.6). A UAV that stays home has no tour feature.
"""

from __future__ import annotations

import json
from typing import Any

from shapely.geometry import mapping

from swarmsearch.export._common import colour, fence, geo_frame, oriented, track_parts
from swarmsearch.plan import Plan
from swarmsearch.vehicles.mission import flying_uavs


def _feature(geometry: Any, **properties: Any) -> dict[str, Any]:
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def _lists(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _lists(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_lists(v) for v in value]
    return value


def feature_collection(plan: Plan) -> dict[str, Any]:
    """The GeoJSON FeatureCollection of a plan."""
    frame = geo_frame(plan)
    inst = plan.instance
    features = [_feature(_lists(mapping(oriented(frame.area_geometry()))), role="area")]
    excluded = frame.exclusion_geometry()
    if excluded is not None:
        features.append(_feature(_lists(mapping(oriented(excluded))), role="exclusion"))
    inside, outside = fence(plan)
    for role, polys in (("fence", inside), ("fence-exclusion", outside)):
        features += [_feature(_lists(mapping(p)), role=role) for p in polys]
    features.append(
        _feature(
            {"type": "Point", "coordinates": [frame.lon, frame.lat]},
            role="launch",
            node=inst.source,
            altitude=frame.altitude,
        )
    )
    owner: dict[int, int] = {}
    for k, tour in enumerate(plan.tours):
        for v in tour:
            owner.setdefault(v, k + 1)
    lonlat = frame.to_lonlat(inst.coords)
    for v in range(inst.n):
        if v == inst.source:
            continue
        features.append(
            _feature(
                {"type": "Point", "coordinates": lonlat[v].tolist()},
                role="waypoint",
                node=v,
                uav=owner.get(v),
                score=float(inst.scores[v]),
            )
        )
    for k in flying_uavs(plan):
        tour = plan.tours[k]
        parts = [p.tolist() for p in track_parts(plan, k)]
        line = (
            {"type": "LineString", "coordinates": parts[0]}
            if len(parts) == 1
            else {"type": "MultiLineString", "coordinates": parts}
        )
        features.append(
            _feature(
                line,
                role="tour",
                uav=k + 1,
                nodes=list(tour),
                via_points=sum(len(p) for p in parts) - len(tour) - 2 * (len(parts) - 1),
                flight_time_s=float(plan.tour_times[k]),
                budget_s=float(inst.budgets[k]),
                altitude=frame.altitude,
                stroke="#" + colour(k),
            )
        )
    return {"type": "FeatureCollection", "features": features}


def render(plan: Plan, stem: str) -> dict[str, bytes]:
    """One ``.geojson`` file for the whole plan."""
    text = json.dumps(feature_collection(plan), indent=1, allow_nan=False)
    return {f"{stem}.geojson": text.encode()}
