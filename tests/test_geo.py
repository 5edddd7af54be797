"""Search areas in latitude/longitude to instances (``swarmsearch area``, ``swarmsearch.geo``).

Geometry is checked independently of the module: containment with shapely on the
GeoJSON as written, distances with pyproj's geodesic (``Geod.inv``) on WGS 84.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from pyproj import Geod
from shapely.geometry import Point, shape

from swarmsearch import Instance, Plan, geo
from swarmsearch import plan as make_plan
from swarmsearch.cli import main
from swarmsearch.errors import SwarmSearchError

GEOD = Geod(ellps="WGS84")
LAUNCH = (47.3690, 8.5390)  # lat, lon: just outside the south-west corner of the area

#: About 1.2 km x 1.1 km near Zurich, with a square hole in the middle.
AREA = {
    "type": "FeatureCollection",
    "features": [
        {
            "type": "Feature",
            "properties": {"name": "test area"},
            "geometry": {
                "type": "Polygon",
                "coordinates": [
                    [
                        [8.540, 47.370],
                        [8.556, 47.370],
                        [8.556, 47.380],
                        [8.540, 47.380],
                        [8.540, 47.370],
                    ],
                    [
                        [8.546, 47.374],
                        [8.549, 47.374],
                        [8.549, 47.377],
                        [8.546, 47.377],
                        [8.546, 47.374],
                    ],
                ],
            },
        }
    ],
}

#: An already-searched strip along the east edge (a bare geometry, not a Feature).
ZONES = {
    "type": "Polygon",
    "coordinates": [
        [[8.552, 47.369], [8.557, 47.369], [8.557, 47.381], [8.552, 47.381], [8.552, 47.369]]
    ],
}


def write(path: Path, data: object) -> Path:
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return path


def geo_instance(**kw: object) -> Instance:
    """A geographic instance over :data:`AREA` (library route)."""
    options: dict = {"spacing": 80.0, "altitude": 45.0}
    options.update(kw)
    budgets = options.pop("budgets", [900.0, 700.0, 0.0])
    return geo.area_instance(geo.parse_area(AREA), LAUNCH, budgets, **options)


def geo_plan(**kw: object) -> Plan:
    """A plan of :func:`geo_instance`; the third UAV (budget 0) stays home."""
    return make_plan(geo_instance(**kw), "gb")


def geodesic(lonlat_a: np.ndarray, lonlat_b: np.ndarray) -> np.ndarray:
    _, _, dist = GEOD.inv(lonlat_a[:, 0], lonlat_a[:, 1], lonlat_b[:, 0], lonlat_b[:, 1])
    return np.asarray(dist)


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


# -- the instance ------------------------------------------------------------------------------
def test_area_command_builds_a_geographic_instance(tmp_path, capsys):
    area, zones = write(tmp_path / "a.geojson", AREA), write(tmp_path / "z.geojson", ZONES)
    out = tmp_path / "i.json"
    argv = ["area", str(area), "--launch", "47.369,8.539", "--uavs", "3", "--spacing", "50"]
    code, text, err = run(
        argv + ["--exclude", str(zones), "--altitude", "60", "-o", str(out)], capsys
    )
    assert code == 0, err
    inst = Instance.load(out)
    assert f"{inst.n - 1} waypoints" in text and inst.n_uavs == 3
    assert inst.frame is not None and inst.frame["altitude"] == 60.0
    # the launch point is the source, at local (0, 0), and maps back to itself
    assert inst.source == 0 and np.allclose(inst.coords[0], 0.0)
    lon, lat = geo.to_lonlat(inst, [0])[0]
    assert abs(lat - LAUNCH[0]) < 1e-9 and abs(lon - LAUNCH[1]) < 1e-9
    # every waypoint lies in the area as written, outside its hole and the exclusion zone
    polygon, excluded = shape(AREA["features"][0]["geometry"]), shape(ZONES)
    points = [Point(p) for p in geo.to_lonlat(inst, range(1, inst.n))]
    assert all(polygon.contains(p) and not excluded.intersects(p) for p in points)
    hole = shape(
        {"type": "Polygon", "coordinates": [AREA["features"][0]["geometry"]["coordinates"][1]]}
    )
    assert not any(hole.intersects(p) for p in points)
    # budgets drawn in minutes from [20, 30] like `generate`
    assert all(20 * 60 <= b <= 30 * 60 for b in inst.budgets)


def test_local_metres_are_geodesic_metres():
    inst = geo_instance(spacing=60.0)
    lonlat = geo.to_lonlat(inst)
    rng = np.random.default_rng(0)
    i, j = rng.integers(0, inst.n, size=(2, 300))
    local = np.hypot(*(inst.coords[i] - inst.coords[j]).T)
    assert np.allclose(local, geodesic(lonlat[i], lonlat[j]), rtol=2e-6, atol=1e-3)
    # neighbours on the grid are `spacing` apart on the ground
    nearest = np.sort(np.hypot(*(inst.coords[1:, None] - inst.coords[None, 1:]).T), axis=0)[1]
    assert np.allclose(nearest, 60.0, atol=1e-6)


def test_lonlat_round_trip_is_exact():
    inst = geo_instance()
    back = geo.from_lonlat(inst, geo.to_lonlat(inst))
    assert np.max(np.abs(back - inst.coords)) < 1e-6


def test_frame_survives_instance_and_plan_files(tmp_path):
    plan = geo_plan()
    plan.save(tmp_path / "p.json")
    again = Plan.load(tmp_path / "p.json").instance
    assert again.digest == plan.instance.digest
    assert np.allclose(geo.to_lonlat(again), geo.to_lonlat(plan.instance), atol=0, rtol=0)
    frame = geo.frame_of(again)
    assert frame.altitude == 45.0 and frame.spacing == 80.0
    assert shape(frame.area).equals(shape(AREA["features"][0]["geometry"]))


def test_camera_footprint_spacing(tmp_path, capsys):
    area, out = write(tmp_path / "a.geojson", AREA), tmp_path / "i.json"
    argv = ["area", str(area), "--launch", "47.369,8.539", "--budgets", "25,30"]
    code, _, err = run(
        argv + ["--altitude", "50", "--hfov", "84", "--overlap", "30", "-o", str(out)], capsys
    )
    assert code == 0, err
    expected = 2 * 50 * math.tan(math.radians(42)) * 0.7
    frame = geo.frame_of(Instance.load(out))
    assert frame.spacing == pytest.approx(expected)
    assert Instance.load(out).budgets == (1500.0, 1800.0)


def test_multipolygon_and_bare_geometry():
    square = AREA["features"][0]["geometry"]["coordinates"][0]
    far = [[x + 0.02, y] for x, y in square]
    area = geo.parse_area({"type": "MultiPolygon", "coordinates": [[square], [far]]})
    inst = geo.area_instance(area, LAUNCH, [600.0], spacing=100.0, max_launch_distance=5000.0)
    lonlat = geo.to_lonlat(inst, range(1, inst.n))
    assert (lonlat[:, 0] > 8.56).any() and (lonlat[:, 0] < 8.556).any()


def test_suggested_spacing_fits():
    with pytest.raises(SwarmSearchError, match=r"would make (\d+) waypoints") as info:
        geo_instance(spacing=5.0, max_waypoints=1000)
    message = str(info.value)
    suggested = float(message.split("at least ")[1].split(" m")[0])
    assert geo_instance(spacing=suggested, max_waypoints=1000).n - 1 <= 1000


# -- errors ----------------------------------------------------------------------------------
def polygon(coords: list) -> dict:
    return {"type": "Polygon", "coordinates": [coords]}


UNCLOSED = polygon([[8.54, 47.37], [8.55, 47.37], [8.55, 47.38], [8.54, 47.38]])
BOWTIE = polygon([[8.54, 47.37], [8.55, 47.38], [8.55, 47.37], [8.54, 47.38], [8.54, 47.37]])
SWAPPED = polygon([[47.37, 8.54], [47.37, 8.55], [47.38, 8.55], [47.38, 8.54], [47.37, 8.54]])
#: A thin square ring: the centre of its bounding box, where a coarse grid's only point
#: falls, is in the hole.
SMALL = {
    "type": "Polygon",
    "coordinates": [
        [[8.540, 47.370], [8.542, 47.370], [8.542, 47.372], [8.540, 47.372], [8.540, 47.370]],
        [
            [8.5402, 47.3702],
            [8.5418, 47.3702],
            [8.5418, 47.3718],
            [8.5402, 47.3718],
            [8.5402, 47.3702],
        ],
    ],
}


BASE = {"--launch": "47.369,8.539", "--uavs": "2", "--spacing": "60"}


@pytest.mark.parametrize(
    ("area", "changes", "message"),
    [
        (UNCLOSED, {}, "does not close"),
        (BOWTIE, {}, "Self-intersection"),
        ({"type": "Polygon", "coordinates": [[[8.54, 95.0]] * 4]}, {}, r"outside \[-90, 90\]"),
        (polygon([[8.54, 47.37], [200.0, 47.37], [8.55, 47.38], [8.54, 47.37]]), {}, "longitude"),
        (AREA, {"--launch": "8.539,47.369"}, "look swapped"),
        (SWAPPED, {}, "look swapped"),
        (AREA, {"--launch": "95,8.5"}, "looks like LON,LAT"),
        (AREA, {"--launch": "47.5,8.539"}, r"is 1\d\.\d\d km from the search area"),
        (AREA, {"--launch": "47.5,8.539", "--max-launch-distance": "20000"}, None),
        (AREA, {"--spacing": "2"}, r"would make \d+ waypoints.*at least [\d.]+ m"),
        (SMALL, {"--spacing": "500"}, "no waypoint inside"),
        ("{not json", {}, "not valid JSON"),
        ({"type": "Banana"}, {}, "unknown GeoJSON type"),
        ({"features": []}, {}, "not a GeoJSON object"),
        ({"type": "FeatureCollection", "features": []}, {}, "no Polygon"),
        ({"type": "Polygon", "coordinates": [[[8.54, "x"]] * 4]}, {}, r"must be \[longitude"),
        (AREA, {"--budgets": "20,30", "--uavs": "3"}, "gives 2 budgets"),
        (AREA, {"--budgets": "20,x"}, "expected minutes"),
        (AREA, {"--launch": "north"}, "expected LAT,LON"),
        (AREA, {"--hfov": "80"}, "either --spacing or --hfov"),
        (AREA, {"--spacing": None}, "give --spacing M"),
    ],
)
def test_area_errors(tmp_path, capsys, area, changes, message):
    path = write(tmp_path / "a.geojson", area)
    out = tmp_path / "i.json"
    options = {**BASE, **changes}
    flat = [x for key, value in options.items() if value is not None for x in (key, value)]
    code, _, err = run(["area", str(path), *flat, "-o", str(out)], capsys)
    if message is None:
        assert code == 0, err
        return
    assert code == 2
    assert err.startswith("swarmsearch: error: ") and err.count("\n") == 1, err
    assert re.search(message, err), err
    assert not out.exists() and not list(tmp_path.glob(".*tmp"))


def test_exclusions_covering_everything(tmp_path, capsys):
    area = write(tmp_path / "a.geojson", AREA)
    zones = write(
        tmp_path / "z.geojson",
        polygon([[8.5, 47.3], [8.6, 47.3], [8.6, 47.4], [8.5, 47.4], [8.5, 47.3]]),
    )
    argv = ["area", str(area), "--launch", "47.369,8.539", "--uavs", "1", "--spacing", "50"]
    code, _, err = run(argv + ["--exclude", str(zones), "-o", str(tmp_path / "i.json")], capsys)
    assert code == 2 and "cover the whole search area" in err


def test_instance_without_frame_has_no_lonlat():
    inst = Instance([[0, 0], [10, 0]], source=0, speed=10.0, budgets=[60.0])
    with pytest.raises(SwarmSearchError, match="no geographic frame"):
        geo.to_lonlat(inst)
