"""Flight-model options of ``generate``, ``area`` and the ``plan`` table.

Reference times come from a plain wind triangle written out here, not from the
production flight model.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from swarmsearch import Instance
from swarmsearch.cli import main
from test_geo import AREA, write


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def leg_time(a: np.ndarray, b: np.ndarray, airspeed: float, wind: tuple[float, float]) -> float:
    """Seconds from a to b holding ``airspeed`` and crabbing so the track stays on a->b.

    The air velocity is ``g u - w`` with ``|g u - w| = airspeed``; ``g`` is the positive
    root of ``g^2 - 2 (w . u) g + |w|^2 - airspeed^2 = 0``.
    """
    d = np.asarray(b, float) - np.asarray(a, float)
    length = math.hypot(*d)
    if length == 0:
        return 0.0
    u = d / length
    p = wind[0] * u[0] + wind[1] * u[1]
    g = p + math.sqrt(p * p - (wind[0] ** 2 + wind[1] ** 2 - airspeed**2))
    return length / g


def generate(tmp_path, capsys, *options: str) -> tuple[int, str, str]:
    argv = ["generate", "random", "--nodes", "40", "--width", "800", "--height", "800"]
    return run([*argv, "--uavs", "3", *options, "-o", str(tmp_path / "i.json")], capsys)


def test_generate_stores_the_flight_model(tmp_path, capsys):
    code, out, err = generate(
        tmp_path,
        capsys,
        *("--speeds", "8,10,12.5", "--wind", "4@270", "--takeoff-time", "30"),
        *("--landing-time", "20,25,30", "--waypoint-time", "1.5"),
    )
    assert code == 0, err
    inst = Instance.load(tmp_path / "i.json")
    assert inst.speeds == (8.0, 10.0, 12.5)
    assert inst.wind == pytest.approx((4.0, 0.0))  # from the west: towards the east
    assert inst.takeoff_time == (30.0,) * 3 and inst.landing_time == (20.0, 25.0, 30.0)
    assert inst.waypoint_time == 1.5
    assert "wind 4.0 m/s from 270 deg" in out


@pytest.mark.parametrize(
    ("text", "towards"),
    [("5@0", (0.0, -5.0)), ("5@90", (-5.0, 0.0)), ("3@180", (0.0, 3.0)), ("0@123", (0.0, 0.0))],
)
def test_wind_is_where_it_blows_from(tmp_path, capsys, text, towards):
    code, _, err = generate(tmp_path, capsys, "--wind", text)
    assert code == 0, err
    assert Instance.load(tmp_path / "i.json").wind == pytest.approx(towards, abs=1e-12)


def test_no_options_no_flight_model(tmp_path, capsys):
    code, out, _ = generate(tmp_path, capsys)
    assert code == 0 and "flight model" not in out
    data = (tmp_path / "i.json").read_text()
    assert all(f not in data for f in ("speeds", "wind", "takeoff_time", "waypoint_time"))


BAD = [
    (("--wind", "10@90"), "at or above the airspeed of UAV 1"),
    (("--speeds", "12,9,12", "--wind", "9.5@0"), "airspeed of UAV 2 (9 m/s)"),
    (("--speeds", "8,10"), "--speeds gives 2 speeds but there are 3 UAVs"),
    (("--speeds", "8,nan,9"), "--speeds 'nan': must be a finite number"),
    (("--speeds", "8,-1,9"), "--speeds '-1': must be positive"),
    (("--speeds", "8,,9"), "expected numbers separated by commas"),
    (("--wind", "6"), "expected SPEED@FROM_DEG"),
    (("--wind=-2@10",), "must not be negative"),
    (("--wind", "2@NaN"), "must be a finite number"),
    (("--wind", "2@361"), "above the limit of 360"),
    (("--takeoff-time", "-5"), "--takeoff-time '-5': must not be negative"),
    (("--landing-time", "inf"), "--landing-time 'inf': must be a finite number"),
    (("--landing-time", "1,2"), "--landing-time gives 2 values but there are 3 UAVs"),
    (("--waypoint-time", "nan"), "--waypoint-time 'nan': must be a finite number"),
]


@pytest.mark.parametrize(("options", "message"), BAD)
def test_generate_refuses_bad_flight_options(tmp_path, capsys, options, message):
    code, _, err = generate(tmp_path, capsys, *options)
    assert code == 2 and err.count("\n") == 1 and message in err, err
    assert "Traceback" not in err and not (tmp_path / "i.json").exists()


def area(tmp_path, capsys, *options: str) -> tuple[int, str, str]:
    path = write(tmp_path / "a.geojson", AREA)
    argv = ["area", str(path), "--launch", "47.369,8.539", "--uavs", "2", "--spacing", "80"]
    return run([*argv, *options, "-o", str(tmp_path / "i.json")], capsys)


def test_area_derives_takeoff_and_landing_from_altitude_and_rates(tmp_path, capsys):
    code, out, err = area(
        tmp_path,
        capsys,
        *("--altitude", "60", "--climb-rate", "3", "--descent-rate", "2.5"),
        *("--speeds", "9,11", "--wind", "3@45", "--waypoint-time", "2"),
    )
    assert code == 0, err
    inst = Instance.load(tmp_path / "i.json")
    assert inst.takeoff_time == (20.0, 20.0) and inst.landing_time == (24.0, 24.0)
    assert inst.speeds == (9.0, 11.0) and inst.waypoint_time == 2.0
    s = 3.0 / math.sqrt(2.0)
    assert inst.wind == pytest.approx((-s, -s))  # from the north-east: towards south-west
    assert "take-off 20 s, landing 24 s" in out


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (("--climb-rate", "0"), "--climb-rate '0': must be positive"),
        (("--descent-rate", "-1"), "--descent-rate '-1': must be positive"),
        (("--descent-rate", "nan"), "must be a finite number"),
        (("--speeds", "9"), "--speeds gives 1 speeds but there are 2 UAVs"),
        (("--wind", "10@0"), "at or above the airspeed"),
        (("--waypoint-time", "-0.5"), "must not be negative"),
    ],
)
def test_area_refuses_bad_flight_options(tmp_path, capsys, options, message):
    code, _, err = area(tmp_path, capsys, *options)
    assert code == 2 and err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "i.json").exists()


def test_plan_prints_speed_and_time_lost_to_wind(tmp_path, capsys):
    inst = Instance(
        [[0, 0], [600, 0], [600, 400], [0, 400]],
        source=0,
        speed=10.0,
        budgets=[600.0, 600.0],
        speeds=[8.0, 12.0],
        wind=[5.0, 0.0],
    )
    inst.save(tmp_path / "i.json")
    code, out, err = run(["plan", str(tmp_path / "i.json"), "-o", str(tmp_path / "p.json")], capsys)
    assert code == 0, err
    header, *rows = out.splitlines()
    assert header.split()[-4:] == ["speed", "(m/s)", "wind", "(min)"]
    from swarmsearch import Plan

    plan = Plan.load(tmp_path / "p.json")
    for k, tour in enumerate(plan.tours):
        cells = rows[k].split()
        assert float(cells[-2]) == inst.speeds[k]
        pts = inst.coords[list(tour)]
        windy = sum(leg_time(a, b, inst.speeds[k], (5.0, 0.0)) for a, b in itertools.pairwise(pts))
        calm = sum(leg_time(a, b, inst.speeds[k], (0.0, 0.0)) for a, b in itertools.pairwise(pts))
        assert float(cells[-1]) == pytest.approx((windy - calm) / 60, abs=0.006)
        if len(set(tour)) > 1:
            assert windy > calm  # a closed tour is always slower in wind
            assert float(cells[1]) == pytest.approx(windy / 60, abs=0.006)


def test_plan_table_of_a_calm_instance_has_no_wind_column(tmp_path, capsys):
    Instance([[0, 0], [100, 0]], source=0, speed=10.0, budgets=[60.0]).save(tmp_path / "i.json")
    code, out, _ = run(["plan", str(tmp_path / "i.json"), "-o", str(tmp_path / "p.json")], capsys)
    assert code == 0 and "speed (m/s)" in out and "wind" not in out
