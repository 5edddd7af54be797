"""``swarmsearch experiment flights``: plans flown on the simulator, planned beside flown."""

from __future__ import annotations

import csv
import itertools
import math

import numpy as np
import pytest

import swarmsearch
from swarmsearch import Instance
from swarmsearch.cli import main
from swarmsearch.experiments.flights import default_instance, fly_plan, planned_curves


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def arrival_times(inst: Instance, k: int, tour: list[int]) -> list[float]:
    """When UAV k reaches each waypoint: take-off, legs by a plain wind triangle, overheads."""
    clock = inst.takeoff_time[k]
    out = []
    for a, b in itertools.pairwise(tour):
        d = inst.coords[b] - inst.coords[a]
        length = math.hypot(*d)
        if length:
            ux, uy = d / length
            p = inst.wind[0] * ux + inst.wind[1] * uy
            g = p + math.sqrt(p * p - (inst.wind[0] ** 2 + inst.wind[1] ** 2 - inst.speeds[k] ** 2))
            clock += length / g
        if b != inst.source:
            out.append(clock)
            clock += inst.waypoint_time
    return out


def test_default_instance_is_the_paper_flight_test():
    inst = default_instance()
    assert inst.n == 50 and inst.n_uavs == 2
    assert inst.coords.min() >= 0 and inst.coords.max() <= 100


def test_flown_waypoints_arrive_when_planned():
    inst = default_instance().replace(
        speeds=[3.0, 4.0], wind=[1.0, -0.5], takeoff_time=[6.0, 4.0], landing_time=5.0
    )
    plan = swarmsearch.plan(inst, "gb", reserve=0.1)
    flight = fly_plan(plan, 0, dt=0.25, variability=0.0, noise=0.0)
    assert not flight.depleted
    for k in range(2):
        expected = arrival_times(inst, k, list(plan.tours[k]))
        assert flight.visited[-1, k] == len(expected) > 5
        # the sample at which the flown count first reaches i is within one step of arrival i
        for i, t in enumerate(expected, start=1):
            first = flight.times[np.argmax(flight.visited[:, k] >= i)]
            assert t <= first + 1e-9 and first - t <= 0.25 + 1e-9
        planned, used = planned_curves(plan, flight.times)
        # planned curve = flown curve, but for a sample that falls on an arrival's rounding
        assert np.count_nonzero(planned[:, k] != flight.visited[:, k]) <= 2
        assert used[-1, k] == pytest.approx(plan.tour_times[k] / inst.budgets[k])
        # no bias: the battery used is the planned one
        assert flight.battery_used[-1, k] == pytest.approx(used[-1, k], abs=1e-9)
        assert flight.landed[k] == pytest.approx(plan.tour_times[k], abs=0.25)


def test_command_writes_figures_series_and_report(tmp_path, capsys):
    inst = default_instance(3)
    inst.save(tmp_path / "i.json")
    out = tmp_path / "out"
    argv = ["experiment", "flights", "--instance", str(tmp_path / "i.json")]
    code, text, err = run([*argv, "--repetitions", "2", "-o", str(out)], capsys)
    assert code == 0, err
    names = sorted(p.name for p in out.iterdir())
    assert names == ["fig9a-waypoints.png", "fig9b-battery.png", "report.md", "series.csv"]
    assert (out / "fig9a-waypoints.png").read_bytes()[:4] == b"\x89PNG"
    report = (out / "report.md").read_text()
    assert "| gb | 2 |" in report and "| dp | 2 |" in report
    with open(out / "series.csv") as fh:
        rows = list(csv.DictReader(fh))
    kinds = {(r["planner"], r["kind"]) for r in rows}
    assert kinds == {("gb", "flown"), ("gb", "planned"), ("dp", "flown"), ("dp", "planned")}
    for name in ("gb", "dp"):
        plan = swarmsearch.plan(inst, name, reserve=0.15)
        last = [r for r in rows if r["planner"] == name and r["kind"] == "planned"][-2:]
        assert sum(int(r["visited"]) for r in last) == len(plan.visited) - 1
    assert "ran out: 0" in text


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--fleet", "mavlink", "--connect", "udpin://0.0.0.0:14540"], "no geographic frame"),
        (["--fleet", "mavlink"], "--fleet mavlink needs one --connect URL per UAV"),
        (["--fleet", "mavlink", "--connect", "udp://x", "--gust", "1"], "shape the simulator"),
        (["--planners", "nope"], "unknown planner 'nope'"),
        (["--reserve", "1.5"], "--reserve 1.5: must be in [0, 1)"),
        (["--connect", "udp://x"], "--connect needs --fleet mavlink"),
    ],
)
def test_command_refuses_bad_input(tmp_path, capsys, options, message):
    code, _, err = run(["experiment", "flights", *options, "-o", str(tmp_path / "o")], capsys)
    assert code == 2 and err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("urls", "message"),
    [
        (["udpin://0.0.0.0:14541"], "1 --connect URL(s) for 2 UAVs (one per UAV"),
        (["udpin://0.0.0.0:14541"] * 2, "every UAV needs its own --connect URL"),
    ],
)
def test_vehicles_are_checked_against_the_instance_before_anything_flies(
    tmp_path, capsys, urls, message
):
    from c2support import MAVLINK_AREA, MAVLINK_LAUNCH
    from swarmsearch import geo

    area = geo.parse_area(MAVLINK_AREA)
    inst = geo.area_instance(area, MAVLINK_LAUNCH, [900.0] * 2, spacing=60.0)
    inst.save(tmp_path / "i.json")
    argv = ["experiment", "flights", "--instance", str(tmp_path / "i.json"), "--fleet", "mavlink"]
    argv += [a for u in urls for a in ("--connect", u)]
    code, _, err = run([*argv, "-o", str(tmp_path / "o")], capsys)
    assert code == 2 and err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "o").exists()
