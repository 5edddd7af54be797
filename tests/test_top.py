"""The TOP benchmark format end to end on a tiny file of our own (``tests/data``).

``tiny.2.a.txt`` is written in Chao, Golden & Wasil's format (``n``, ``m``, ``tmax``,
then ``x y score`` per point; first point = start, last point = end). Its optimum is
brute-forced here, so these tests need neither ``../shared`` nor a stored answer.
"""

from __future__ import annotations

import csv
import math
import shutil
from pathlib import Path

import pytest

from reference import best_score, independent_violations
from swarmsearch import Instance, Plan, plan
from swarmsearch.cli import main
from swarmsearch.top import read_top

TINY = Path(__file__).parent / "data" / "tiny.2.a.txt"


def _raw(path: Path) -> tuple[dict[str, float], list[tuple[float, float, float]]]:
    """The file read as plain text: the three header values and the point lines."""
    lines = [ln.split() for ln in path.read_text().splitlines() if ln.strip()]
    header = {key: float(value) for key, value in lines[:3]}
    points = [(float(x), float(y), float(s)) for x, y, s in lines[3:]]
    return header, points


@pytest.fixture(scope="module")
def optimum() -> float:
    return best_score(read_top(TINY))


def test_the_reader_maps_the_file_as_chao_defines_it():
    header, points = _raw(TINY)
    inst = Instance.load(TINY)  # the same reader behind every command
    assert inst.n == header["n"] == len(points)
    assert inst.n_uavs == header["m"]
    assert inst.budgets == (header["tmax"],) * int(header["m"])
    assert inst.speed == 1.0
    assert inst.starts == (0,) * int(header["m"])  # every path starts at the first point
    assert inst.source == len(points) - 1  # ... and ends at the last
    assert inst.coords.tolist() == [[x, y] for x, y, _ in points]
    assert inst.scores.tolist() == [s for _, _, s in points]
    assert inst.travel_time(0, 1) == pytest.approx(math.dist(points[0][:2], points[1][:2]))


def test_the_tiny_file_is_a_real_orienteering_problem(optimum):
    header, points = _raw(TINY)
    total = sum(s for _, _, s in points)
    # the budget matters: some score is reachable, but not all of it
    assert 0 < optimum < total
    assert math.dist(points[0][:2], points[-1][:2]) < header["tmax"]


@pytest.mark.parametrize(("method", "options"), [("p3", {}), ("swarm", {"iterations": 60})])
def test_planners_find_the_brute_force_optimum(optimum, method, options):
    inst = read_top(TINY)
    result = plan(inst, method, rng=0, **options)
    assert independent_violations(inst, result.tours) == []
    assert result.score == pytest.approx(optimum)


def test_plan_command_reads_the_top_file(tmp_path, capsys):
    out = tmp_path / "p.json"
    assert main(["plan", str(TINY), "-a", "gb", "-o", str(out)]) == 0
    assert "score" in capsys.readouterr().out
    saved = Plan.load(out)
    assert all(t[0] == 0 and t[-1] == saved.instance.n - 1 for t in saved.tours)
    assert independent_violations(saved.instance, saved.tours) == []


def test_experiment_top_on_the_tiny_file(tmp_path, optimum, capsys):
    """Two copies of the file: one with its optimum as the reference, one with less.

    The exact planner P3 must reach the optimum on both (gap 0 on the first) and save a
    verified plan for the second, whose reference it beats.
    """
    bench = tmp_path / "bench"
    bench.mkdir()
    shutil.copy(TINY, bench / "tiny.2.a.txt")
    shutil.copy(TINY, bench / "tiny.2.b.txt")
    (bench / "reference-scores.txt").write_text(
        f"tiny.2.a.txt {optimum:g}\ntiny.2.b.txt {optimum - 5:g}\n"
    )
    out = tmp_path / "out"
    argv = ["experiment", "top", "--benchmarks", str(bench), "--instances", "tiny.*.txt"]
    code = main([*argv, "--algorithm", "p3", "-o", str(out)])
    assert code == 0, capsys.readouterr().err
    with (out / "results.csv").open() as fh:
        rows = {row["instance"]: row for row in csv.DictReader(fh)}
    assert sorted(rows) == ["tiny.2.a.txt", "tiny.2.b.txt"]
    for row in rows.values():
        assert row["feasible"] == "True" and float(row["score"]) == pytest.approx(optimum)
    assert float(rows["tiny.2.a.txt"]["gap_pct"]) == pytest.approx(0.0)
    assert float(rows["tiny.2.b.txt"]["gap_pct"]) < 0
    assert rows["tiny.2.b.txt"]["note"].startswith("above reference")
    (saved,) = out.glob("*.json")
    assert saved.name == "tiny.2.b.p3.json"
    verified = Plan.load(saved, read_top(bench / "tiny.2.b.txt"))
    assert verified.is_feasible() and verified.score == pytest.approx(optimum)
    assert "tiny" in (out / "summary.md").read_text()
