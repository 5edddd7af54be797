"""The committed example areas (hillside, Svalbard, antimeridian): routing, fences, coverage.

The figures are computed by examples/check_examples.py from the GeoJSON files as written
(shapely, pyproj), not from the package's own geometry: legs inside zones, clearance,
footprint coverage, fences. Also the formats across the antimeridian, DJI camera
actions and the camera options.
"""

from __future__ import annotations

import importlib.util
import json
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lxml import etree
from shapely.geometry import LineString

from swarmsearch import Instance, Plan, geo
from swarmsearch import plan as make_plan
from swarmsearch.cli import main
from swarmsearch.vehicles.mission import MAV_CMD_NAV_WAYPOINT, mission_points, uav_mission

EXAMPLES = Path(__file__).parent.parent / "examples"
SPECS = json.loads((EXAMPLES / "areas.json").read_text())
WPML = "http://www.dji.com/wpmz/1.0.2"


def _checker():
    spec = importlib.util.spec_from_file_location("check_examples", EXAMPLES / "check_examples.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def checked(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    checker = _checker()
    root = tmp_path_factory.mktemp("examples")
    return {name: checker.check(name, spec, root) | {"dir": root} for name, spec in SPECS.items()}


@pytest.mark.parametrize("name", list(SPECS))
def test_example_flies_clear_of_zones_and_covers_the_area(checked, name):
    row = checked[name]
    assert row["legs_inside_zones"] == 0 and row["metres_inside_zones"] == 0.0
    assert row["min_distance_m"] >= 20.0 - 1e-6  # --zone-margin
    assert row["footprint_coverage_all"] >= 0.98
    assert row["fence_ok"]
    # waypoints keep --edge-margin (half the footprint's smaller side) from edges and zones;
    # the projections of the test and the package differ by far less than 1 cm
    assert row["closest_waypoint_to_edge_or_zone_m"] >= row["edge_margin_m"] - 0.01


def test_hillside_is_routed_around_the_corridor(checked):
    assert checked["hillside"]["via_points"] > 0


def test_antimeridian_tracks_and_fences_are_cut(checked, tmp_path):
    root = checked["antimeridian"]["dir"]
    plan = Plan.load(root / "antimeridian-plan.json")
    assert (
        main(["export", str(root / "antimeridian-plan.json"), "-f", "geojson", "-o", str(tmp_path)])
        == 0
    )
    data = json.loads((tmp_path / "antimeridian-plan.geojson").read_text())
    tours = [f for f in data["features"] if f["properties"]["role"] == "tour"]
    crossing = 0
    for feature in tours:
        geom = feature["geometry"]
        parts = geom["coordinates"] if geom["type"] == "MultiLineString" else [geom["coordinates"]]
        for part in parts:
            lons = np.array([p[0] for p in part])
            assert np.all(np.abs(lons) <= 180.0)
            assert np.all(np.abs(np.diff(lons)) < 1.0)  # no 360° jump inside a piece
        if geom["type"] == "MultiLineString":
            crossing += 1
            ends = [parts[i][-1][0] for i in range(len(parts) - 1)]
            assert all(abs(abs(e) - 180.0) < 1e-9 for e in ends)
    assert crossing >= 1
    del plan
    fences = [f for f in data["features"] if f["properties"]["role"] == "fence"]
    assert len(fences) == 2  # one each side of 180°
    for f in fences:
        ring = np.array(f["geometry"]["coordinates"][0])
        assert np.ptp(ring[:, 0]) < 1.0
        x, y = ring[:-1, 0], ring[:-1, 1]
        assert np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0  # counter-clockwise


def test_negative_launch_is_read(tmp_path):
    spec = SPECS["antimeridian"]
    area = str(EXAMPLES / spec["area"])
    out_space, out_equals = tmp_path / "a.json", tmp_path / "b.json"
    base = ["area", area, "--uavs", "2", "--spacing", "150"]
    assert main([*base, "--launch", "-16.8065,179.999", "-o", str(out_space)]) == 0
    assert main([*base, "--launch=-16.8065,-179.999", "-o", str(out_equals)]) == 0
    assert geo.frame_of(Instance.load(out_space)).lat == -16.8065
    assert geo.frame_of(Instance.load(out_equals)).lon == -179.999


def test_via_points_are_plain_waypoints_in_missions(checked):
    root = checked["hillside"]["dir"]
    plan = Plan.load(root / "hillside-plan.json")
    inst = plan.instance
    for k, tour in enumerate(plan.tours):
        if len(set(tour)) < 2:
            continue
        points, visits = mission_points(plan, k)
        items = uav_mission(plan, k)
        waypoints = [it for it in items if it.command == MAV_CMD_NAV_WAYPOINT]
        assert len(waypoints) == len(points) and visits.sum() == len(tour) - 2
        # the mission, flown straight between its items, stays out of the zones
        frame = geo.frame_of(inst)
        lonlat = np.array([[frame.lon, frame.lat]] + [[w.lon, w.lat] for w in waypoints])
        xy = np.vstack([frame.from_lonlat(lonlat), [[0.0, 0.0]]])
        zones = geo.frame_of(inst).exclusion_geometry()
        flown = LineString(frame.to_lonlat(xy))
        assert not flown.crosses(zones) and flown.intersection(zones).length == 0.0
    assert geo.crossings(inst, dict(enumerate(plan.tours))) == []


def test_dji_photos_at_visits_only(checked, tmp_path):
    root = checked["hillside"]["dir"]
    plan = Plan.load(root / "hillside-plan.json")
    assert main(["export", str(root / "hillside-plan.json"), "-f", "dji", "-o", str(tmp_path)]) == 0
    k = next(k for k, t in enumerate(plan.tours) if len(set(t)) > 1)
    with zipfile.ZipFile(tmp_path / f"hillside-plan-uav{k + 1}.kmz") as archive:
        wpml = etree.fromstring(archive.read("wpmz/waylines.wpml"))
    ns = {"w": WPML}
    marks = wpml.findall(".//{http://www.opengis.net/kml/2.2}Placemark")
    photos = wpml.findall(".//w:actionActuatorFunc", ns)
    funcs = [p.text for p in photos]
    _, visits = mission_points(plan, k)
    assert len(marks) == len(visits) and funcs.count("takePhoto") == int(visits.sum())
    assert funcs.count("gimbalRotate") == 1
    assert wpml.findtext(".//w:payloadInfo/w:payloadEnumValue", namespaces=ns) == "66"
    assert float(wpml.findtext(".//w:globalRTHHeight", namespaces=ns)) >= 50.0


def test_camera_footprint_from_hfov_vfov_and_sensor(tmp_path):
    area = str(EXAMPLES / "svalbard.geojson")
    base = ["area", area, "--launch", SPECS["svalbard"]["launch"], "--uavs", "2"]
    out = tmp_path / "i.json"
    cam = ["--altitude", "40", "--hfov", "80", "--sensor", "4x3", "--overlap", "25"]
    assert main([*base, *cam, "--front-overlap", "10", "-o", str(out)]) == 0
    frame = geo.frame_of(Instance.load(out))
    across = 2 * 40 * math.tan(math.radians(40))
    along = across * 3 / 4  # the sensor's aspect, at the same distance
    assert frame.footprint == pytest.approx((across, along))
    assert frame.spacing == pytest.approx(across * 0.75)
    assert frame.spacing_along == pytest.approx(along * 0.9)
    assert frame.edge_margin == pytest.approx(along / 2)
    vfov = ["--altitude", "40", "--hfov", "80", "--vfov", "50", "--grid-angle", "30"]
    assert main([*base, *vfov, "-o", str(out)]) == 0
    frame = geo.frame_of(Instance.load(out))
    assert frame.footprint[1] == pytest.approx(2 * 40 * math.tan(math.radians(25)))
    assert frame.grid_angle == 30.0


def test_bad_camera_options(tmp_path, capsys):
    area = str(EXAMPLES / "svalbard.geojson")
    base = ["area", area, "--launch", SPECS["svalbard"]["launch"], "--uavs", "2", "--hfov", "80"]
    for extra, message in (
        (["--vfov", "50", "--sensor", "4x3"], "either --vfov or --sensor"),
        (["--sensor", "4by3"], "expected WIDTHxHEIGHT"),
        (["--grid-angle", "north"], "expected degrees or 'auto'"),
        (["--overlap", "100"], "--overlap: must be in"),
    ):
        out = tmp_path / "i.json"
        try:
            code = main([*base, *extra, "-o", str(out)])
        except SystemExit as exit_:  # argparse's own usage errors
            code = exit_.code
        err = capsys.readouterr().err
        assert code == 2 and message in err and not out.exists(), err


def test_plan_of_example_is_feasible(checked):
    for name in SPECS:
        plan = Plan.load(checked[name]["dir"] / f"{name}-plan.json")
        assert plan.is_feasible()
        again = make_plan(plan.instance, "gb")
        assert again.tours == plan.tours  # deterministic
