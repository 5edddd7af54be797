"""Climbs and descents over terrain are flight time (``area --dem``).

The reference times here are written out from the autopilots' rule (the 3-D line with
the horizontal and vertical speeds each capped: the slower of the two wins), with
heights from the hill's formula at each point (not from the package's terrain grid).
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

import swarmsearch
from swarmsearch import Instance, geo
from swarmsearch.c2.sim import SimFleet
from swarmsearch.errors import InvalidInstanceError, UnsupportedError
from test_c2_flight import fly
from test_terrain import UTM, hill, make, write_dem

pytest.importorskip("rasterio")

ALTITUDE = 40.0  # what test_terrain.make asks for
SPEED = 10.0  # swarmsearch area's default


def height(inst: Instance, xy: np.ndarray) -> np.ndarray:
    """Flight height above the launch at local points, from the hill's formula."""
    lonlat = geo.frame_of(inst).to_lonlat(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
    ground = hill(*map(np.asarray, UTM.transform(lonlat[:, 0], lonlat[:, 1])))
    launch = hill(*map(np.asarray, UTM.transform(8.539, 47.369)))
    return ALTITUDE + ground - launch


def segment_seconds(inst: Instance, a, b, climb: float, descent: float) -> float:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    flat = math.hypot(*(b - a)) / SPEED
    dz = float(height(inst, b)[0] - height(inst, a)[0])
    return max(flat, dz / climb if dz > 0 else -dz / descent)


@pytest.fixture(scope="module")
def hilly(tmp_path_factory) -> Instance:
    tmp = tmp_path_factory.mktemp("hill")
    code, out = make(tmp, write_dem(tmp / "hill.tif"))
    assert code == 0
    return Instance.load(out)


def test_legs_take_their_climb_or_descent_when_it_is_longer(hilly):
    inst = hilly
    assert inst.vertical is not None and not inst.symmetric
    rng = np.random.default_rng(3)
    nodes = rng.choice(inst.n, size=40, replace=False)
    slowed = 0
    for i, j in itertools.permutations(nodes[:20], 2):
        expected = segment_seconds(inst, inst.coords[i], inst.coords[j], 2.5, 1.5)
        got = inst.travel_time(int(i), int(j), 0)
        # heights from the sampled grid differ from the formula by centimetres
        assert got == pytest.approx(expected, abs=0.05), (i, j)
        slowed += expected > math.hypot(*(inst.coords[j] - inst.coords[i])) / SPEED + 1.0
    assert slowed >= 5  # the hill really costs time on some legs
    # the neighbours of the steepest leg: down at 1.5 m/s is slower than up at 2.5 m/s
    h = height(inst, inst.coords)
    near = [
        (abs(h[i] - h[j]), i, j)
        for i, j in itertools.combinations(range(inst.n), 2)
        if math.dist(inst.coords[i], inst.coords[j]) < 130.0
    ]
    _, i, j = max(near)
    lo, hi = (i, j) if h[i] < h[j] else (j, i)
    assert inst.travel_time(hi, lo, 0) > inst.travel_time(lo, hi, 0)
    assert inst.travel_time(hi, lo, 0) == pytest.approx((h[hi] - h[lo]) / 1.5, abs=0.05)


def test_plans_honour_the_hill_and_flat_plans_do_not(hilly):
    flat_frame = {k: v for k, v in geo.frame_of(hilly).to_dict().items() if k != "terrain"}
    tight = [1100.0, 1100.0]
    hill_inst = hilly.replace(budgets=tight)
    plan = swarmsearch.plan(hill_inst, "gb")
    assert plan.is_feasible()
    for k, tour in enumerate(plan.tours):
        legs = sum(
            segment_seconds(hill_inst, hill_inst.coords[a], hill_inst.coords[b], 2.5, 1.5)
            for a, b in itertools.pairwise(tour)
        )
        assert legs <= tight[k] + 0.05 * len(tour)  # the grid's centimetres
    # a plan made in flat still air, with budgets it just fits, runs over them on the hill
    flat = hilly.replace(budgets=tight, frame=flat_frame)
    assert flat.vertical is None
    flat_plan = swarmsearch.plan(flat, "gb")
    exact = list(flat_plan.tour_times)
    on_hill = swarmsearch.Plan(instance=hilly.replace(budgets=exact), tours=flat_plan.tours)
    assert not on_hill.is_feasible()
    assert max(t - e for t, e in zip(on_hill.tour_times, exact, strict=True)) > 10.0


def test_symmetric_planners_refuse_unequal_rates_and_take_equal_ones(hilly):
    with pytest.raises(UnsupportedError, match="climbs over terrain"):
        swarmsearch.plan(hilly, "cv-ax")
    level = hilly.replace(climb_rate=2.0, descent_rate=2.0)
    assert level.symmetric
    assert swarmsearch.plan(level, "cv-ax").is_feasible()


@pytest.mark.parametrize("rate", [-1.0, 0.0, float("nan"), 51.0, "fast", True])
def test_bad_rates_are_refused(hilly, rate):
    with pytest.raises(InvalidInstanceError, match="climb_rate"):
        hilly.replace(climb_rate=rate)


def test_rates_round_trip_and_the_cli_sets_and_checks_them(tmp_path, capsys):
    dem = write_dem(tmp_path / "hill.tif")
    code, out = make(tmp_path, dem, "--climb-rate", "4", "--descent-rate", "3")
    assert code == 0
    inst = Instance.load(out)
    doc = json.loads(Path(out).read_text())
    assert (doc["climb_rate"], doc["descent_rate"]) == (4.0, 3.0)
    assert (inst.vertical.climb_rate, inst.vertical.descent_rate) == (4.0, 3.0)
    assert inst.takeoff_time[0] == pytest.approx(ALTITUDE / 4.0)
    assert "climbs over terrain at 4 m/s up, 3 m/s down" in capsys.readouterr().out
    again = tmp_path / "again.json"
    code, _ = make(tmp_path, dem, "--climb-rate", "80")
    err = capsys.readouterr().err
    assert code == 2 and "--climb-rate" in err and err.count("\n") == 1, err
    assert not again.exists()


def test_the_simulator_flies_the_climbs_and_detours(tmp_path):
    zone = {
        "type": "Polygon",
        "coordinates": [
            [[8.5395, 47.3712], [8.5535, 47.3712], [8.5535, 47.3720], [8.5395, 47.3720]]
            + [[8.5395, 47.3712]]
        ],
    }
    (tmp_path / "zone.geojson").write_text(json.dumps(zone))
    code, out = make(
        tmp_path, write_dem(tmp_path / "hill.tif"), "--exclude", str(tmp_path / "zone.geojson")
    )
    assert code == 0
    inst = Instance.load(out)
    assert inst.airspace is not None and inst.vertical is not None
    plan = swarmsearch.plan(inst, "gb")
    k = max(range(inst.n_uavs), key=lambda k: len(plan.tours[k]))
    tour = list(plan.tours[k])
    routed = [
        a
        for a, b in itertools.pairwise(tour)
        if len(inst.leg_route(inst.coords[a], inst.coords[b]))
    ]
    assert routed  # some leg goes around the zone
    # the detoured legs: each via-point at its own height, segment by segment
    for a, b in itertools.pairwise(tour):
        pts = np.vstack(
            [inst.coords[a], inst.leg_route(inst.coords[a], inst.coords[b]), inst.coords[b]]
        )
        expected = sum(segment_seconds(inst, p, q, 2.5, 1.5) for p, q in itertools.pairwise(pts))
        assert inst.travel_time(a, b, 0) == pytest.approx(expected, abs=0.05 * len(pts))
    fleet = SimFleet(inst, variability=0.0, noise=0.0)
    _, reached = fly(fleet, k, tour[1:], dt=0.25)
    used = (1 - fleet.vehicles[k].energy / fleet.vehicles[k].capacity) * inst.budgets[k]
    assert used == pytest.approx(plan.tour_times[k], rel=1e-9)
    assert reached == [v for v in tour[1:] if v != inst.source]


def test_the_exported_mission_flies_the_planned_time_with_its_climbs(hilly, tmp_path):
    """Duration from the ``.waypoints`` file alone: geodesic legs at the file's speed,
    the file's heights at the rates; without the climbs it would be more than 1 % off."""
    from pymavlink import mavwp
    from pyproj import Geod

    from swarmsearch import export

    geod = Geod(ellps="WGS84")
    slow = hilly.replace(climb_rate=1.0, descent_rate=0.8)  # a heavy climber
    plan = swarmsearch.plan(slow, "gb")
    k = max(range(slow.n_uavs), key=lambda k: len(plan.tours[k]))
    path = tmp_path / "uav.waypoints"
    path.write_bytes(export.render(plan, "wpl", "p")[f"p-uav{k + 1}.waypoints"])
    loader = mavwp.MAVWPLoader()
    loader.load(str(path))
    items = [loader.wp(i) for i in range(loader.count())]
    speed = next(it.param2 for it in items if it.command == 178)
    takeoff = next(it for it in items if it.command == 22)
    # launch at the take-off height, the waypoints, back over the launch (RTL)
    points = [(takeoff.y, takeoff.x, takeoff.z)]
    points += [(it.y, it.x, it.z) for it in items[1:] if it.command == 16]
    points.append(points[0])
    flat = climbs = 0.0
    for (lon1, lat1, z1), (lon2, lat2, z2) in itertools.pairwise(points):
        metres = geod.inv(lon1, lat1, lon2, lat2)[2]
        dz = z2 - z1
        flat += metres / speed
        climbs += max(metres / speed, dz / 1.0 if dz > 0 else -dz / 0.8)
    planned = plan.tour_times[k] - slow.takeoff_time[k] - slow.landing_time[k]
    assert climbs == pytest.approx(planned, rel=0.01)
    assert abs(flat / planned - 1) > 0.01
