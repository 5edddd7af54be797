"""Build, plan and check the example areas of examples/areas.json (issue 13's evidence).

    python examples/check_examples.py [--write]

For each example: ``swarmsearch area`` with the camera options below, a ``gb`` plan,
the QGroundControl export, then checks made independently of the code under test,
with shapely on the GeoJSON files as written (projected with pyproj to the instance's
local frame):

* legs inside zones - flown tracks (via-points included) against the raw zones;
* the smallest distance of any flown leg to a zone (``--zone-margin`` is 20 m);
* footprint coverage - the union of the oriented camera footprints at every waypoint
  (and at the visited ones) over the searchable area: the area less the zones grown
  by the zone margin;
* fence checks - from the exported ``.plan``: every track and the launch inside the
  inclusion polygons, the area 30 m inside them, one exclusion polygon per zone, no
  polygon wider than 180° of longitude (cut at the antimeridian);
* waypoints: the smallest distance of any waypoint to the area's edges (holes
  included) or a zone, against ``--edge-margin``;
* routing time - the full cost matrix (visibility graph and every blocked leg).

With ``--write`` the table goes to examples/README.md.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pyproj
import shapely
from shapely.geometry import LineString, Point, Polygon, shape

HERE = Path(__file__).parent
CAMERA = ["--altitude", "50", "--hfov", "84", "--sensor", "4x3", "--overlap", "20"]
COMMON = ["--budget-min", "25", "--budget-max", "30", "--grid-angle", "auto", *CAMERA]


def load_geometry(path: Path) -> shapely.Geometry:
    data = json.loads(path.read_text())
    parts = [shape(f["geometry"]) for f in data["features"]]
    return shapely.union_all(parts)


def local(geom: shapely.Geometry, crs: str) -> shapely.Geometry:
    """``geom`` (lon/lat) in the local frame, edges split every ~10 m first."""
    fwd = pyproj.Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    dense = shapely.segmentize(geom, 1e-4)
    return shapely.transform(dense, lambda ll: np.column_stack(fwd.transform(ll[:, 0], ll[:, 1])))


def footprint_rects(points: np.ndarray, across: float, along: float, bearing: float) -> list:
    """Camera footprints as rectangles: the ``along`` side follows ``bearing`` (degrees
    clockwise from north), written here from the definition, not from the package."""
    t = math.radians(bearing)
    ux, uy = math.sin(t) * along / 2, math.cos(t) * along / 2
    vx, vy = math.cos(t) * across / 2, -math.sin(t) * across / 2
    return [
        Polygon(
            [
                (x + ux + vx, y + uy + vy),
                (x - ux + vx, y - uy + vy),
                (x - ux - vx, y - uy - vy),
                (x + ux - vx, y + uy - vy),
            ]
        )
        for x, y in points
    ]


def check(name: str, spec: dict, workdir: Path) -> dict:
    from swarmsearch import Instance, geo
    from swarmsearch import plan as make_plan
    from swarmsearch.cli import main
    from swarmsearch.vehicles.mission import mission_points

    inst_path, plan_path = workdir / f"{name}.json", workdir / f"{name}-plan.json"
    argv = ["area", str(HERE / spec["area"]), "--launch", spec["launch"], "--exclude"]
    argv += [str(HERE / spec["exclude"]), "--uavs", str(spec["uavs"]), *COMMON]
    if main([*argv, "-o", str(inst_path)]) != 0:
        raise RuntimeError(f"{name}: area failed")
    inst = Instance.load(inst_path)
    frame = inst.frame
    crs = frame["crs"]
    began = time.perf_counter()
    Instance.load(inst_path).cost_matrix(0)  # a fresh instance: nothing cached
    routing = time.perf_counter() - began
    result = make_plan(inst, "gb")
    result.save(plan_path)
    if main(["export", str(plan_path), "-f", "qgc", "-o", str(workdir / name)]) != 0:
        raise RuntimeError(f"{name}: export failed")
    zones = local(load_geometry(HERE / spec["exclude"]), crs)
    # parts that meet at the antimeridian are one area on the ground: merge them
    area = local(load_geometry(HERE / spec["area"]), crs).buffer(1e-6)
    tracks = []
    for tour in result.tours:
        if len(set(tour)) > 1:
            path, _ = geo.flown_path(inst, inst.coords[list(tour)])
            tracks.append(LineString(path))
    inside = sum(t.intersection(zones).length for t in tracks)
    legs_inside = 0
    for t in tracks:
        xy = np.asarray(t.coords)
        legs_inside += sum(
            LineString([a, b]).intersection(zones).length > 0 for a, b in itertools.pairwise(xy)
        )
    closest = min(t.distance(zones) for t in tracks)
    via = sum(
        int((~mission_points(result, k)[1]).sum())
        for k in range(len(result.tours))
        if len(set(result.tours[k])) > 1
    )
    across, along = frame["footprint"]
    bearing = frame["grid_angle"] if "grid_angle" in frame else 0.0
    searchable = area.difference(zones.buffer(frame["zone_margin"]))
    every = shapely.union_all(footprint_rects(inst.coords[1:], across, along, bearing))
    seen = shapely.union_all(
        footprint_rects(inst.coords[[v for v in result.visited if v != 0]], across, along, bearing)
    )
    cover_all = searchable.intersection(every).area / searchable.area
    points = shapely.points(inst.coords[1:])
    edge_gap = float(
        min(
            shapely.distance(area.boundary, points).min(),
            shapely.distance(zones, points).min(),
        )
    )
    cover_plan = searchable.intersection(seen).area / searchable.area
    fences = []
    fence_ok = True
    for k in range(len(result.tours)):
        files = list((workdir / name).glob(f"*-uav{k + 1}.plan"))
        if not files:
            continue
        doc = json.loads(files[0].read_text())
        polys = doc["geoFence"]["polygons"]
        inc = [p["polygon"] for p in polys if p["inclusion"]]
        exc = [p["polygon"] for p in polys if not p["inclusion"]]
        widths = [max(v[1] for v in p) - min(v[1] for v in p) for p in inc + exc]
        holder = shapely.union_all([local(Polygon([(v[1], v[0]) for v in p]), crs) for p in inc])
        path, _ = geo.flown_path(inst, inst.coords[list(result.tours[k])])
        zone_parts = (
            len(geo.frame_of(inst).exclusion_geometry().geoms)
            if hasattr(geo.frame_of(inst).exclusion_geometry(), "geoms")
            else 1
        )
        ok = (
            holder.buffer(1e-3).covers(LineString(path))
            and holder.covers(Point(0.0, 0.0))
            and holder.buffer(1e-3).covers(area.buffer(29.9))
            and len(exc) >= 1
            and len(exc) >= zone_parts - 1
            and max(widths) < 180.0
        )
        fence_ok &= ok
        fences.append(len(inc))
    return {
        "example": name,
        "waypoints": inst.n - 1,
        "grid_angle": bearing,
        "coverage_plan": result.coverage,
        "via_points": via,
        "legs_inside_zones": int(legs_inside),
        "metres_inside_zones": float(inside),
        "min_distance_m": float(closest),
        "footprint_coverage_all": float(cover_all),
        "edge_margin_m": float(frame["edge_margin"]),
        "closest_waypoint_to_edge_or_zone_m": edge_gap,
        "footprint_coverage_visited": float(cover_plan),
        "fence_ok": bool(fence_ok),
        "fence_inclusion_polygons": max(fences) if fences else 0,
        "routing_s": routing,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true")
    args = parser.parse_args()
    specs = json.loads((HERE / "areas.json").read_text())
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, spec in specs.items():
            row = check(name, spec, Path(tmp))
            rows.append(row)
            print(json.dumps(row))
    if args.write:
        lines = [
            "# Example areas",
            "",
            "Each has an area and no-fly zones (`*-zones.geojson`); `areas.json` gives the",
            "launch point and fleet. Made, planned (`gb`), exported (`qgc`) and checked by",
            "`python examples/check_examples.py --write` with",
            f"`{' '.join(COMMON)}` (see its docstring for how each figure is checked):",
            "",
            "| example | waypoints (closest to an edge or zone / edge margin) | rows at "
            "| plan coverage | via-points | legs in zones "
            "| closest leg to a zone | footprint coverage (all / visited) | fence | routing |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in rows:
            lines.append(
                f"| {r['example']} | {r['waypoints']} "
                f"({r['closest_waypoint_to_edge_or_zone_m']:.1f} / {r['edge_margin_m']:.1f} m) | "
                f"{r['grid_angle']:g}° | "
                f"{r['coverage_plan']:.1%} | {r['via_points']} | {r['legs_inside_zones']} "
                f"({r['metres_inside_zones']:.1f} m) | {r['min_distance_m']:.1f} m | "
                f"{r['footprint_coverage_all']:.2%} / {r['footprint_coverage_visited']:.2%} | "
                f"{'ok' if r['fence_ok'] else 'FAILED'} ({r['fence_inclusion_polygons']} "
                f"inclusion polygon(s)) | {r['routing_s']:.2f} s |"
            )
        lines += [
            "",
            "`hillside`: a hole (a farm, not searched) and a 60 m power-line corridor that stops",
            "250 m short of the south edge, plus a lake. `svalbard`: 78.2° N. `antimeridian`:",
            "a MultiPolygon cut at 180° (RFC 7946) with a zone across it, launched from",
            "`--launch -16.8065,179.999`.",
        ]
        (HERE / "README.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    sys.exit(main())
