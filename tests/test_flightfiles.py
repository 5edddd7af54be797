"""Mission files carry the flight model: every tour's duration recomputed from the file.

Each exported file (QGC ``.plan``, ``QGC WPL 110``, DJI WPML and the items ``upload``
sends) is parsed here; its waypoints' geodesic leg lengths and azimuths (pyproj, not
the instance's projection), its speed (``DO_CHANGE_SPEED`` or WPML speeds), the
instance's wind and take-off/landing/waypoint times give the tour's duration by a plain
wind triangle written out below, which must match ``plan.tour_times`` within 1 %.
"""

from __future__ import annotations

import io
import itertools
import json
import math
import zipfile
from collections.abc import Sequence

import numpy as np
import pytest
from lxml import etree
from pymavlink import mavwp
from pyproj import Geod

from swarmsearch import Plan, export
from swarmsearch import plan as make_plan
from swarmsearch.cli import main
from swarmsearch.vehicles.mission import mission_nodes, uav_mission, with_home
from test_geo import geo_instance

GEOD = Geod(ellps="WGS84")
KML = "http://www.opengis.net/kml/2.2"
WPML = "http://www.dji.com/wpmz/1.0.2"
NS = {"k": KML, "wpml": WPML}
#: 5 m/s blowing towards the north-east (from 225 degrees), in the frame's east/north metres.
WIND = (5.0 * math.sin(math.radians(45.0)), 5.0 * math.cos(math.radians(45.0)))
SPEEDS = (9.0, 13.0, 7.0)
TAKEOFF, LANDING, WAYPOINT = (30.0, 20.0, 0.0), (25.0, 12.0, 0.0), 2.0


def ground_speed(airspeed: float, wind: Sequence[float], azimuth_deg: float) -> float:
    """Speed over the ground along a track of ``azimuth_deg`` (true) at ``airspeed``.

    The air velocity ``a = g u - w`` must have length ``airspeed``:
    ``g^2 - 2 g (w . u) + |w|^2 - airspeed^2 = 0``, and ``g`` is the positive root.
    """
    ux, uy = math.sin(math.radians(azimuth_deg)), math.cos(math.radians(azimuth_deg))
    along = wind[0] * ux + wind[1] * uy
    c = wind[0] ** 2 + wind[1] ** 2 - airspeed**2
    return along + math.sqrt(along * along - c)


def origin(plan: Plan) -> tuple[float, float]:
    """The launch point (lon, lat) of the instance's frame (DJI files do not hold it)."""
    assert plan.instance.frame is not None
    point = plan.instance.frame["origin"]
    return float(point["lon"]), float(point["lat"])


def duration(
    plan: Plan,
    k: int,
    lonlat: Sequence[tuple[float, float]],
    airspeed: float,
    launch: tuple[float, float],
) -> float:
    """Take-off, launch -> waypoints -> launch at ``airspeed`` in the wind, overheads, landing."""
    points = [launch, *lonlat, launch]
    legs = 0.0
    for (lon1, lat1), (lon2, lat2) in itertools.pairwise(points):
        azimuth, _, metres = GEOD.inv(lon1, lat1, lon2, lat2)
        if metres > 0:
            legs += metres / ground_speed(airspeed, plan.instance.wind, azimuth)
    overheads = plan.instance.waypoint_time * len(lonlat)
    return plan.instance.takeoff_time[k] + legs + overheads + plan.instance.landing_time[k]


@pytest.fixture(scope="module")
def plan() -> Plan:
    inst = geo_instance().replace(
        speeds=list(SPEEDS),
        wind=list(WIND),
        takeoff_time=list(TAKEOFF),
        landing_time=list(LANDING),
        waypoint_time=WAYPOINT,
    )
    result = make_plan(inst, "gb")
    assert result.is_feasible() and len(mission_nodes(result, 0)) > 5
    assert len(mission_nodes(result, 1)) > 5 and result.tours[2] == (0, 0)
    return result


def check(
    plan: Plan,
    k: int,
    lonlat: list[tuple[float, float]],
    airspeed: float,
    launch: tuple[float, float],
) -> None:
    assert airspeed == SPEEDS[k]
    assert len(lonlat) == len(mission_nodes(plan, k))
    assert launch == pytest.approx(origin(plan), abs=1e-7)
    planned = plan.tour_times[k]
    assert duration(plan, k, lonlat, airspeed, launch) == pytest.approx(planned, rel=0.01)


def test_the_wind_matters_in_this_plan(plan):
    """Without the wind the same files would be more than 1 % off: the check can fail."""
    still = plan.instance.replace(wind=None)
    for k in (0, 1):
        assert abs(still.tour_time(k, plan.tours[k]) / plan.tour_times[k] - 1) > 0.01


def test_tail_wind_leg_faster_than_head_wind_return():
    east, west = ground_speed(10.0, (4.0, 0.0), 90.0), ground_speed(10.0, (4.0, 0.0), 270.0)
    assert (east, west) == pytest.approx((14.0, 6.0))
    assert ground_speed(10.0, (0.0, 6.0), 90.0) == pytest.approx(8.0)  # 6-8-10 cross wind


@pytest.mark.parametrize("k", [0, 1])
def test_wpl_file_flies_the_plan(plan, k, tmp_path):
    text = export.render(plan, "wpl", "p")[f"p-uav{k + 1}.waypoints"].decode()
    loader = mavwp.MAVWPLoader()
    path = tmp_path / "uav.waypoints"
    path.write_text(text)
    loader.load(str(path))
    items = [loader.wp(i) for i in range(loader.count())]
    speeds = [it for it in items if it.command == 178]
    waypoints = [it for it in items[1:] if it.command == 16]
    assert len(speeds) == 1 and speeds[0].param1 == 0  # airspeed
    assert items.index(speeds[0]) < items.index(waypoints[0])
    takeoff = next(it for it in items if it.command == 22)
    check(plan, k, [(w.y, w.x) for w in waypoints], speeds[0].param2, (takeoff.y, takeoff.x))


@pytest.mark.parametrize("k", [0, 1])
def test_qgc_plan_flies_the_plan(plan, k):
    doc = json.loads(export.render(plan, "qgc", "p")[f"p-uav{k + 1}.plan"])
    items = doc["mission"]["items"]
    speeds = [it for it in items if it["command"] == 178]
    waypoints = [it for it in items if it["command"] == 16]
    assert len(speeds) == 1 and speeds[0]["params"][0] == 0
    assert items.index(speeds[0]) < items.index(waypoints[0])
    speed = speeds[0]["params"][1]
    assert doc["mission"]["cruiseSpeed"] == doc["mission"]["hoverSpeed"] == speed
    lat, lon, _ = doc["mission"]["plannedHomePosition"]
    check(plan, k, [(w["params"][5], w["params"][4]) for w in waypoints], speed, (lon, lat))


@pytest.mark.parametrize("k", [0, 1])
def test_uploaded_items_fly_the_plan(plan, k):
    from swarmsearch.geo import frame_of

    for items in (uav_mission(plan, k), with_home(uav_mission(plan, k), frame_of(plan.instance))):
        speeds = [it for it in items if it.command == 178]
        waypoints = [it for it in items if it.command == 16 and it.frame == 3]
        assert len(speeds) == 1 and speeds[0].param1 == 0
        assert speeds[0].seq < waypoints[0].seq
        takeoff = next(it for it in items if it.command == 22)
        launch = (takeoff.y / 1e7, takeoff.x / 1e7)
        check(plan, k, [(w.y / 1e7, w.x / 1e7) for w in waypoints], speeds[0].param2, launch)


@pytest.mark.parametrize("k", [0, 1])
def test_dji_kmz_flies_the_plan_through_its_waypoints(plan, k):
    data = export.render(plan, "dji", "p")[f"p-uav{k + 1}.kmz"]
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        waylines = etree.fromstring(archive.read("wpmz/waylines.wpml"))
        template = etree.fromstring(archive.read("wpmz/template.kml"))
    folder = waylines.find("k:Document/k:Folder", NS)
    marks = folder.findall("k:Placemark", NS)
    speeds = {float(m.findtext("wpml:waypointSpeed", namespaces=NS)) for m in marks}
    speeds.add(float(folder.findtext("wpml:autoFlightSpeed", namespaces=NS)))
    assert len(speeds) == 1
    modes = [
        m.findtext("wpml:waypointTurnParam/wpml:waypointTurnMode", namespaces=NS) for m in marks
    ]
    # no stop at the waypoints between the first and the last
    assert set(modes[1:-1]) == {"toPointAndPassWithContinuityCurvature"}
    assert {modes[0], modes[-1]} == {"toPointAndStopWithContinuityCurvature"}
    assert {m.findtext("wpml:useStraightLine", namespaces=NS) for m in marks} == {"1"}
    tfolder = template.find("k:Document/k:Folder", NS)
    assert float(tfolder.findtext("wpml:autoFlightSpeed", namespaces=NS)) in speeds
    assert tfolder.findtext("wpml:globalWaypointTurnMode", namespaces=NS) == modes[1]
    lonlat = [
        tuple(float(v) for v in m.findtext("k:Point/k:coordinates", namespaces=NS).split(","))
        for m in marks
    ]
    check(plan, k, lonlat, speeds.pop(), origin(plan))  # type: ignore[arg-type]


@pytest.mark.parametrize("speed", [15.5, 0.8])
def test_dji_refuses_a_speed_the_aircraft_cannot_fly(plan, tmp_path, capsys, speed):
    inst = plan.instance.replace(speeds=[9.0, speed, 7.0], wind=None)
    path = tmp_path / "fast.json"
    Plan(inst, plan.tours).save(path)
    code = main(["export", str(path), "--format", "dji", "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert f"UAV 2: planned speed {speed:g} m/s" in err and "1-15 m/s" in err
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


def test_dji_accepts_the_limit(plan):
    inst = plan.instance.replace(speeds=[15.0, 1.0, 7.0], wind=None)
    files = export.render(Plan(inst, plan.tours), "dji", "p")
    assert sorted(files) == ["p-uav1.kmz", "p-uav2.kmz"]


def test_files_of_a_calm_plan_state_the_common_speed():
    result = make_plan(geo_instance(speed=12.0), "gb")
    doc = json.loads(export.render(result, "qgc", "p")["p-uav1.plan"])
    speed = next(it for it in doc["mission"]["items"] if it["command"] == 178)
    assert speed["params"][:2] == [0, 12.0] and doc["mission"]["cruiseSpeed"] == 12.0
    wp = np.array(
        [
            (it["params"][5], it["params"][4])
            for it in doc["mission"]["items"]
            if it["command"] == 16
        ]
    )
    check_calm = duration(result, 0, [tuple(p) for p in wp], 12.0, origin(result))
    assert check_calm == pytest.approx(result.tour_times[0], rel=0.01)
