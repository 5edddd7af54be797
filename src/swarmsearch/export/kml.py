"""KML for Google Earth: the search area, exclusion zones, the launch point and one
coloured track per flying UAV, all in one file.

A track is the flown path, via-points of routed legs included, cut at the antimeridian
(a ``MultiGeometry`` of ``LineString`` pieces where it crosses 180°). With a terrain
(``area --dem``) the tracks are ``absolute``: the ground elevations of the DEM plus the
flown heights, what the UAV flies. Without one, heights are flown relative to the launch
point, which no KML altitude mode expresses, and the launch point's ground elevation is
unknown: tracks are drawn ``clampToGround`` (where the UAV is over the ground, not a
made-up height) and their description says the height.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence

import numpy as np
from shapely.geometry import Polygon

from swarmsearch.export._common import colour, geo_frame, polygons, track_parts
from swarmsearch.plan import Plan
from swarmsearch.vehicles.mission import flying_uavs

KML_NS = "http://www.opengis.net/kml/2.2"


def _el(parent: ET.Element, tag: str, text: str | None = None) -> ET.Element:
    child = ET.SubElement(parent, f"{{{KML_NS}}}{tag}")
    if text is not None:
        child.text = text
    return child


def _coords(points: Sequence[Sequence[float]] | np.ndarray, alt: float) -> str:
    return " ".join(f"{float(lon)!r},{float(lat)!r},{alt:g}" for lon, lat in points)


def kml_colour(rgb: str, alpha: str = "ff") -> str:
    """KML colours are ``aabbggrr``."""
    return alpha + rgb[4:6] + rgb[2:4] + rgb[0:2]


def _style(doc: ET.Element, sid: str, line: str, fill: str | None = None) -> None:
    style = _el(doc, "Style")
    style.set("id", sid)
    ls = _el(style, "LineStyle")
    _el(ls, "color", line)
    _el(ls, "width", "3")
    ps = _el(style, "PolyStyle")
    _el(ps, "color", fill or "00000000")
    _el(ps, "fill", "1" if fill else "0")


def _polygon(parent: ET.Element, name: str, style: str, poly: Polygon) -> None:
    mark = _el(parent, "Placemark")
    _el(mark, "name", name)
    _el(mark, "styleUrl", f"#{style}")
    geom = _el(mark, "Polygon")
    _el(geom, "tessellate", "1")
    rings = [("outerBoundaryIs", poly.exterior)] + [("innerBoundaryIs", r) for r in poly.interiors]
    for tag, ring in rings:
        _el(_el(_el(geom, tag), "LinearRing"), "coordinates", _coords(list(ring.coords), 0.0))


def kml_document(plan: Plan, name: str) -> ET.ElementTree:
    """The KML document of a whole plan."""
    frame = geo_frame(plan)
    terrain = frame.terrain_model()
    root = ET.Element(f"{{{KML_NS}}}kml")
    doc = _el(root, "Document")
    _el(doc, "name", name)
    _style(doc, "area", kml_colour("00a000"), kml_colour("00a000", "33"))
    _style(doc, "exclusion", kml_colour("d00000"), kml_colour("d00000", "55"))
    for k in range(len(plan.tours)):
        _style(doc, f"uav{k + 1}", kml_colour(colour(k)))
    for i, poly in enumerate(polygons(frame.area_geometry())):
        _polygon(doc, f"search area {i + 1}", "area", poly)
    excluded = frame.exclusion_geometry()
    for i, poly in enumerate(polygons(excluded) if excluded is not None else []):
        _polygon(doc, f"exclusion zone {i + 1}", "exclusion", poly)
    launch = _el(doc, "Placemark")
    _el(launch, "name", "launch")
    _el(_el(launch, "Point"), "coordinates", _coords([(frame.lon, frame.lat)], 0.0))
    for k in flying_uavs(plan):
        tour = plan.tours[k]
        mark = _el(doc, "Placemark")
        _el(mark, "name", f"UAV {k + 1}")
        _el(
            mark,
            "description",
            f"{len(tour) - 2} waypoints, {plan.tour_times[k] / 60:.1f} of "
            f"{plan.instance.budgets[k] / 60:.1f} min, flown {frame.altitude:g} m above "
            + (
                "the launch point (drawn on the ground)"
                if terrain is None
                else "the ground (DEM), drawn at those heights above sea level"
            ),
        )
        _el(mark, "styleUrl", f"#uav{k + 1}")
        parts = track_parts(plan, k)
        holder = _el(mark, "MultiGeometry") if len(parts) > 1 else mark
        for part in parts:
            line = _el(holder, "LineString")
            _el(line, "tessellate", "1")
            if terrain is None:
                _el(line, "altitudeMode", "clampToGround")
                _el(line, "coordinates", _coords(part, 0.0))
            else:
                amsl = terrain.launch + frame.heights(frame.from_lonlat(part))
                text = " ".join(
                    f"{float(lon)!r},{float(lat)!r},{float(z):.2f}"
                    for (lon, lat), z in zip(part, amsl, strict=True)
                )
                _el(line, "altitudeMode", "absolute")
                _el(line, "coordinates", text)
    ET.register_namespace("", KML_NS)
    return ET.ElementTree(root)


def render(plan: Plan, stem: str) -> dict[str, bytes]:
    """One ``.kml`` file for the whole plan."""
    tree = kml_document(plan, stem)
    ET.indent(tree)
    root = tree.getroot()
    assert root is not None
    return {f"{stem}.kml": ET.tostring(root, encoding="utf-8", xml_declaration=True)}
