"""Mission files (``swarmsearch export``), read back by independent real parsers.

WPL: pymavlink's ``mavwp.MAVWPLoader``; ``.plan``: MAVSDK's
``MissionRaw.import_qgroundcontrol_mission_from_string`` (the native MAVSDK needs a
connected system for the plugin, so a MAVSDK autopilot on loopback is started);
GeoJSON: the ``geojson`` package's validation and shapely; KML and WPML: lxml with
their namespaces. Every position is projected back and compared with the instance.
"""

from __future__ import annotations

import itertools
import json
import zipfile
from collections.abc import Iterator
from pathlib import Path

import geojson as geojson_lib
import numpy as np
import pytest
import shapely
from lxml import etree
from pymavlink import mavwp
from shapely.geometry import LineString, Point, Polygon, mapping, shape

from c2support import free_udp_port
from needs import unavailable
from swarmsearch import Instance, Plan, generators, geo
from swarmsearch import plan as make_plan
from swarmsearch.cli import main
from swarmsearch.instance import thaw
from swarmsearch.vehicles.mission import mission_nodes
from test_geo import geo_instance, geo_plan

KML = "http://www.opengis.net/kml/2.2"
WPML = "http://www.dji.com/wpmz/1.0.2"
TOLERANCE = 0.1  # metres


@pytest.fixture(scope="module")
def plan() -> Plan:
    return geo_plan()


@pytest.fixture(scope="module")
def exported(plan: Plan, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Every format exported through the command line, into one folder per format."""
    root = tmp_path_factory.mktemp("export")
    plan.save(root / "search.json")
    out = {}
    for fmt in ("qgc", "wpl", "kml", "geojson", "dji"):
        assert (
            main(["export", str(root / "search.json"), "--format", fmt, "-o", str(root / fmt)]) == 0
        )
        out[fmt] = root / fmt
    return out


def assert_positions(plan: Plan, lonlat: np.ndarray, nodes: list[int]) -> None:
    """Lon/lat read from a file sit within :data:`TOLERANCE` of the nodes' local metres."""
    xy = geo.from_lonlat(plan.instance, lonlat)
    error = np.hypot(*(xy - plan.instance.coords[nodes]).T)
    assert len(lonlat) == len(nodes) and error.max() < TOLERANCE, error.max()


def test_the_plan_has_an_idle_uav(plan):
    assert plan.tours[2] == (0, 0) and all(len(mission_nodes(plan, k)) > 5 for k in (0, 1))


def test_one_file_per_flying_uav(exported):
    for fmt, suffix in (("qgc", ".plan"), ("wpl", ".waypoints"), ("dji", ".kmz")):
        names = sorted(p.name for p in exported[fmt].iterdir())
        assert names == [f"search-uav1{suffix}", f"search-uav2{suffix}"]
    assert [p.name for p in exported["kml"].iterdir()] == ["search.kml"]
    assert [p.name for p in exported["geojson"].iterdir()] == ["search.geojson"]


# -- QGC WPL 110 -------------------------------------------------------------------------------
@pytest.mark.parametrize("k", [0, 1])
def test_wpl_read_by_pymavlink(plan, exported, k):
    path = exported["wpl"] / f"search-uav{k + 1}.waypoints"
    lines = path.read_text().splitlines()
    assert lines[0] == "QGC WPL 110" and all(len(ln.split("\t")) == 12 for ln in lines[1:])
    loader = mavwp.MAVWPLoader()
    nodes = mission_nodes(plan, k)
    assert loader.load(str(path)) == len(nodes) + 4
    items = [loader.wp(i) for i in range(loader.count())]
    assert [it.seq for it in items] == list(range(len(items)))
    home, takeoff, speed, *waypoints, rtl = items
    # DO_CHANGE_SPEED, speed type 0 (airspeed), the UAV's planned speed, throttle unchanged
    assert (speed.command, speed.param1, speed.param2, speed.param3) == (
        178,
        0,
        plan.instance.speeds[k],
        -1,
    )
    frame = geo.frame_of(plan.instance)
    assert (home.frame, home.command) == (0, 16)
    assert (home.x, home.y) == pytest.approx((frame.lat, frame.lon), abs=1e-9)
    assert (takeoff.command, takeoff.frame, takeoff.z) == (22, 3, frame.altitude)
    assert rtl.command == 20
    assert {(w.command, w.frame, w.z) for w in waypoints} == {(16, 3, frame.altitude)}
    assert_positions(plan, np.array([[w.y, w.x] for w in waypoints]), nodes)


# -- QGroundControl .plan ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def mission_raw() -> Iterator[object]:
    """MAVSDK's MissionRaw plugin of a ground station connected to a MAVSDK autopilot."""
    try:
        import mavsdk
        from mavsdk.plugins.mission_raw.mission_raw import MissionRaw
    except Exception as err:  # not installed, or the native library cannot load here
        unavailable(f"MAVSDK cannot run here: {err}")
    mavsdk.log_subscribe(lambda *_: True)
    port = free_udp_port()
    autopilot = mavsdk.Mavsdk(
        mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.AUTOPILOT)
    )
    autopilot.add_any_connection(f"udpout://127.0.0.1:{port}")
    station = mavsdk.Mavsdk(
        mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    )
    station.add_any_connection(f"udpin://127.0.0.1:{port}")
    system = station.first_autopilot(10.0)
    if system is None:
        unavailable("the loopback MAVSDK autopilot did not show up")
    yield MissionRaw(system)
    station.destroy()
    autopilot.destroy()


@pytest.mark.parametrize("k", [0, 1])
def test_qgc_plan_read_by_mavsdk(plan, exported, mission_raw, k):
    text = (exported["qgc"] / f"search-uav{k + 1}.plan").read_text()
    doc = json.loads(text)
    assert (doc["fileType"], doc["version"], doc["mission"]["version"]) == ("Plan", 1, 2)
    assert doc["rallyPoints"]["points"] == [] and doc["geoFence"]["circles"] == []
    assert doc["mission"]["cruiseSpeed"] == plan.instance.speeds[k]
    assert doc["mission"]["hoverSpeed"] == plan.instance.speeds[k]
    imported = mission_raw.import_qgroundcontrol_mission_from_string(text)
    items = imported.mission_items
    nodes = mission_nodes(plan, k)
    assert len(items) == len(nodes) + 3 and [it.seq for it in items] == list(range(len(items)))
    takeoff, speed, *waypoints, rtl = items
    assert (speed.command, speed.param1, speed.param2) == (178, 0, plan.instance.speeds[k])
    altitude = geo.frame_of(plan.instance).altitude
    assert (takeoff.command, takeoff.frame, takeoff.z) == (22, 3, altitude)
    assert rtl.command == 20
    assert {(w.command, w.frame, w.z) for w in waypoints} == {(16, 3, altitude)}
    assert_positions(plan, np.array([[w.y / 1e7, w.x / 1e7] for w in waypoints]), nodes)
    # the geofence comes back as one inclusion polygon (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION)
    fence = imported.geofence_items
    assert fence and {f.command for f in fence} == {5001}


def test_qgc_fence_holds_every_flight(plan, exported):
    frame = geo.frame_of(plan.instance)
    area = shapely.transform(frame.area_geometry(), frame.from_lonlat)
    for k in (0, 1):
        doc = json.loads((exported["qgc"] / f"search-uav{k + 1}.plan").read_text())
        (fence,) = doc["geoFence"]["polygons"]
        assert fence["inclusion"] is True and len(fence["polygon"]) <= 60
        ring = frame.from_lonlat(np.array([(lon, lat) for lat, lon in fence["polygon"]]))
        holder = Polygon(ring)
        tour = plan.instance.coords[list(plan.tours[k])]
        assert holder.covers(LineString(tour))
        # the fence keeps --fence-margin (30 m) around the area and the launch point
        assert holder.covers(area.buffer(30.0 - 1e-6))
        assert holder.exterior.distance(Point(0.0, 0.0)) >= 30.0 - 1e-6


# -- GeoJSON ---------------------------------------------------------------------------------
def test_geojson_valid_and_exact(plan, exported):
    text = (exported["geojson"] / "search.geojson").read_text()
    collection = geojson_lib.loads(text)
    assert collection.is_valid, collection.errors()
    by_role: dict[str, list] = {}
    for feature in collection["features"]:
        assert shape(feature["geometry"]).is_valid
        by_role.setdefault(feature["properties"]["role"], []).append(feature)
    frame = geo.frame_of(plan.instance)
    (area,) = by_role["area"]
    assert shape(area["geometry"]).equals(shape(frame.area))
    waypoints = by_role["waypoint"]
    assert len(waypoints) == plan.instance.n - 1
    assert_positions(
        plan,
        np.array([f["geometry"]["coordinates"] for f in waypoints]),
        [f["properties"]["node"] for f in waypoints],
    )
    tours = sorted(by_role["tour"], key=lambda f: f["properties"]["uav"])
    assert [f["properties"]["uav"] for f in tours] == [1, 2]  # UAV 3 stays home
    for k, feature in enumerate(tours):
        assert feature["properties"]["nodes"] == list(plan.tours[k])
        assert_positions(plan, np.array(feature["geometry"]["coordinates"]), list(plan.tours[k]))
    (launch,) = by_role["launch"]
    assert Point(launch["geometry"]["coordinates"]).equals(Point(frame.lon, frame.lat))


# -- KML ----------------------------------------------------------------------------------------
def parse_coords(text: str) -> np.ndarray:
    return np.array([[float(v) for v in c.split(",")] for c in text.split()])


def test_kml_lines_and_area(plan, exported):
    root = etree.parse(str(exported["kml"] / "search.kml")).getroot()
    assert root.tag == f"{{{KML}}}kml"
    ns = {"k": KML}
    lines = root.findall(".//k:Placemark/k:LineString/k:coordinates", ns)
    assert len(lines) == 2  # UAV 3 stays home
    # heights are flown above the launch point: no KML mode says that, so the tracks
    # are drawn on the ground and the description says the height
    modes = root.findall(".//k:Placemark/k:LineString/k:altitudeMode", ns)
    assert {m.text for m in modes} == {"clampToGround"}
    for k, line in enumerate(lines):
        coords = parse_coords(line.text)
        assert np.all(coords[:, 2] == 0.0)
        assert_positions(plan, coords[:, :2], list(plan.tours[k]))
    described = root.findall(".//k:Placemark/k:description", ns)
    assert all("45 m above the launch point" in d.text for d in described)
    styles = {
        s.get("id"): s.findtext("k:LineStyle/k:color", namespaces=ns)
        for s in root.iter(f"{{{KML}}}Style")
    }
    colours = [styles[f"uav{k + 1}"] for k in range(len(lines))]
    assert len(set(colours)) == len(colours) and all(len(c) == 8 for c in colours)
    (area,) = root.findall(".//k:Polygon", ns)
    outer = parse_coords(
        area.findtext("k:outerBoundaryIs/k:LinearRing/k:coordinates", namespaces=ns)
    )
    inner = area.findall("k:innerBoundaryIs/k:LinearRing/k:coordinates", ns)
    kml_area = Polygon(outer[:, :2], [parse_coords(r.text)[:, :2] for r in inner])
    assert len(inner) == 1 and kml_area.equals(shape(geo.frame_of(plan.instance).area))


# -- DJI WPML ------------------------------------------------------------------------------------
@pytest.mark.parametrize("k", [0, 1])
def test_dji_kmz(plan, exported, k):
    with zipfile.ZipFile(exported["dji"] / f"search-uav{k + 1}.kmz") as archive:
        assert sorted(archive.namelist()) == ["wpmz/template.kml", "wpmz/waylines.wpml"]
        docs = {name: etree.fromstring(archive.read(name)) for name in archive.namelist()}
    ns = {"k": KML, "wpml": WPML}
    nodes = mission_nodes(plan, k)
    altitude = geo.frame_of(plan.instance).altitude
    for name, root in docs.items():
        assert root.tag == f"{{{KML}}}kml" and root.nsmap["wpml"] == WPML, name
        config = root.find("k:Document/wpml:missionConfig", ns)
        assert config.findtext("wpml:finishAction", namespaces=ns) == "goHome"
        marks = root.findall("k:Document/k:Folder/k:Placemark", ns)
        assert [int(m.findtext("wpml:index", namespaces=ns)) for m in marks] == list(
            range(len(nodes))
        )
        lonlat = np.array(
            [parse_coords(m.findtext("k:Point/k:coordinates", namespaces=ns))[0] for m in marks]
        )
        assert_positions(plan, lonlat, nodes)
    waylines = docs["wpmz/waylines.wpml"]
    folder = waylines.find("k:Document/k:Folder", ns)
    assert folder.findtext("wpml:executeHeightMode", namespaces=ns) == "relativeToStartPoint"
    heights = {float(h.text) for h in folder.iterfind("k:Placemark/wpml:executeHeight", ns)}
    assert heights == {altitude}
    template = docs["wpmz/template.kml"].find("k:Document/k:Folder", ns)
    assert template.findtext("wpml:templateType", namespaces=ns) == "waypoint"


# -- legs across exclusion zones ---------------------------------------------------------------
#: A north-south band through the middle of the test area: the east half is only reached
#: by legs that cut across it.
BAND = shape(
    {
        "type": "Polygon",
        "coordinates": [
            [[8.5500, 47.3685], [8.5512, 47.3685], [8.5512, 47.3815], [8.5500, 47.3815]]
            + [[8.5500, 47.3685]]
        ],
    }
)


def metres_inside(plan: Plan, a: int, b: int, zone: Polygon, step: float = 0.25) -> float:
    """Length of the leg a->b inside ``zone``, by sampling it every ``step`` metres."""
    pa, pb = plan.instance.coords[a], plan.instance.coords[b]
    length = float(np.hypot(*(pb - pa)))
    count = max(int(length / step), 1)
    t = (np.arange(count) + 0.5) / count
    points = geo.frame_of(plan.instance).to_lonlat(pa + t[:, None] * (pb - pa))
    return length * float(np.mean([zone.contains(Point(p)) for p in points]))


def straight_legs(budgets: list[float]) -> Instance:
    """An instance over the area with :data:`BAND` as a zone but no airspace, as made
    before routing existed: its legs fly straight across the band. (The band cuts the
    area in two, so ``area`` now refuses it: see tests/test_airspace.py.)"""
    base = geo_instance(budgets=budgets)
    frame = thaw(base.frame)
    frame["exclusions"] = json.loads(json.dumps(mapping(BAND)))
    lonlat = geo.to_lonlat(base)
    keep = [0] + [v for v in range(1, base.n) if not BAND.intersects(Point(lonlat[v]))]
    return Instance(base.coords[keep], 0, base.speed, budgets, frame=frame)


def test_legs_across_exclusion_zones_are_found(tmp_path, caplog):
    plan = make_plan(straight_legs([1500.0, 1500.0]), "gb")
    found = {(c.a, c.b): c for c in geo.crossings(plan.instance, dict(enumerate(plan.tours)))}
    assert found, "the east half is reached across the band"
    for k, tour in enumerate(plan.tours):
        for a, b in itertools.pairwise(tour):
            inside = metres_inside(plan, a, b, BAND)
            if (a, b) in found:
                assert found[a, b].uav == k and abs(found[a, b].metres - inside) < 1.0
            else:
                assert inside <= geo.CROSSING_TOLERANCE + 0.5
    # the command warns, once, and still writes the files
    plan.save(tmp_path / "p.json")
    code = main(["export", str(tmp_path / "p.json"), "--format", "wpl", "-o", str(tmp_path)])
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert code == 0 and len(warnings) == 1 and f"{len(found)} leg(s)" in warnings[0]
    assert len(list(tmp_path.glob("p-uav*.waypoints"))) == 2


def test_plan_command_warns_about_crossings(tmp_path, caplog):
    straight_legs([1500.0, 1500.0]).save(tmp_path / "i.json")
    argv = ["plan", str(tmp_path / "i.json"), "-a", "gb", "-o", str(tmp_path / "p.json")]
    assert main(argv) == 0
    plan = Plan.load(tmp_path / "p.json")
    found = geo.crossings(plan.instance, dict(enumerate(plan.tours)))
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert found and len(warnings) == 1 and warnings[0].startswith(f"{len(found)} leg(s)")


def test_no_crossing_warning_without_zones(plan, tmp_path, caplog):
    assert (
        geo.crossings(plan.instance, dict(enumerate(plan.tours))) == []
    )  # holes are not searched, but legs may cross them
    plan.save(tmp_path / "p.json")
    assert main(["export", str(tmp_path / "p.json"), "--format", "kml", "-o", str(tmp_path)]) == 0
    assert not [r for r in caplog.records if r.levelname == "WARNING"]


# -- errors ----------------------------------------------------------------------------------------
def test_export_needs_a_geographic_plan(tmp_path, capsys):
    inst = generators.grid(4, 4, 300, 300, n_uavs=1, rng=0)
    make_plan(inst, "gb").save(tmp_path / "p.json")
    code = main(
        ["export", str(tmp_path / "p.json"), "--format", "qgc", "-o", str(tmp_path / "out")]
    )
    err = capsys.readouterr().err
    assert code == 2 and "no geographic frame" in err and err.count("\n") == 1
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


def test_export_of_a_missing_plan(tmp_path, capsys):
    code = main(["export", str(tmp_path / "nope.json"), "--format", "kml", "-o", str(tmp_path)])
    assert code == 2 and "no such file" in capsys.readouterr().err


def test_no_temporary_files_left(exported):
    for folder in exported.values():
        assert not [p for p in folder.iterdir() if p.name.startswith(".")]
