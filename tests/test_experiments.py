"""Experiments: metrics on hand-made tours, configuration, seeding, and end-to-end runs."""

from __future__ import annotations

import contextlib
import csv
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from swarmsearch import Instance, Plan, SwarmSearchError
from swarmsearch.cli import main
from swarmsearch.experiments import metrics, runner
from swarmsearch.experiments.scenario import (
    ConfigError,
    Experiment,
    Network,
    build_instance,
    experiment_from_toml,
    load_experiment,
    paper_experiment,
)

# -- metrics on a hand-made plan ------------------------------------------------------------------
#
#   node 2 (0,200) --- node 4 (100,200)          speed 10 m/s: 100 m = 10 s
#     |                   |
#   node 1 (0,100)     node 3 (100,100)          node 5 (500,500) is never visited
#     |
#   node 0 = s (0,0)
COORDS = [[0, 0], [0, 100], [0, 200], [100, 100], [100, 200], [500, 500]]
SQRT2 = math.sqrt(2.0)


def _plan() -> Plan:
    inst = Instance(COORDS, source=0, speed=10.0, budgets=[55.0, 53.0, 100.0, 10.0])
    tours = [
        [0, 1, 2, 4, 3, 0],  # 10, 10, 10, 10, 10*sqrt2: arrives at 0, 10, 20, 30, 40, 54.14 s
        [0, 2, 4, 0],  # 20, 10, 10*sqrt5: arrives at 0, 20, 30, 52.36 s
        [0, 1, 0],  # battery never below 80 %
        [0, 0],  # stays home
    ]
    return Plan(inst, tours)


def test_elapsed_and_battery_levels() -> None:
    plan = _plan()
    np.testing.assert_allclose(metrics.elapsed_times(plan, 0), [0, 10, 20, 30, 40, 40 + 10 * SQRT2])
    np.testing.assert_allclose(
        metrics.battery_levels(plan, 0), 1 - np.array([0, 10, 20, 30, 40, 40 + 10 * SQRT2]) / 55
    )
    np.testing.assert_allclose(metrics.battery_levels(plan, 3), [1.0, 1.0])


def test_low_battery_points() -> None:
    plan = _plan()
    # UAV 0: levels 1, .818, .636, .455, .273 (node 3), .016 (back at s)
    assert metrics.low_battery_node(plan, 0, 0.30) == 3
    assert metrics.low_battery_node(plan, 0, 0.25) == 0  # only on the last leg, at s
    # UAV 1: levels 1, .623, .434, .012: below 30 % only back at s
    assert metrics.low_battery_node(plan, 1, 0.30) == 0
    assert metrics.low_battery_node(plan, 2, 0.30) is None
    assert metrics.low_battery_node(plan, 3, 0.30) is None
    # mean over the UAVs that reach the threshold: node 3 (100 sqrt2 m) and s (0 m)
    assert metrics.low_battery_distance(plan, 0.30) == pytest.approx(100 * SQRT2 / 2)
    assert metrics.low_battery_distance(plan, 0.25) == 0.0
    assert math.isnan(metrics.low_battery_distance(plan, 0.01))


def test_threshold_is_strict() -> None:
    inst = Instance([[0, 0], [0, 100]], source=0, speed=10.0, budgets=[40.0])
    plan = Plan(inst, [[0, 1, 0]])  # levels 1, 0.75, 0.5
    assert metrics.low_battery_node(plan, 0, 0.75) == 0  # 0.75 is not below 0.75
    assert metrics.low_battery_node(plan, 0, 0.76) == 1


def test_coverage_distance_and_flight_times() -> None:
    plan = _plan()
    assert metrics.coverage(plan) == pytest.approx(5 / 6)
    expected = (100 + 200 + 100 * SQRT2 + 100 * math.sqrt(5)) / 4  # the source left out
    assert metrics.mean_node_distance(plan) == pytest.approx(expected)
    times = [40 + 10 * SQRT2, 30 + 10 * math.sqrt(5), 20.0, 0.0]
    np.testing.assert_allclose(metrics.flight_times(plan), times)
    assert metrics.total_flight_time(plan) == pytest.approx(sum(times))
    assert math.isnan(metrics.runtime(plan))


def test_metrics_of_an_idle_fleet() -> None:
    inst = Instance([[0, 0], [0, 100]], source=0, speed=10.0, budgets=[60.0, 0.0])
    plan = Plan(inst, [[0, 0], [0, 0]])
    assert math.isnan(metrics.mean_node_distance(plan))
    assert math.isnan(metrics.low_battery_distance(plan, 0.3))
    assert metrics.coverage(plan) == 0.5


def test_plan_metrics_row_fills_the_raw_columns() -> None:
    row = metrics.plan_metrics(_plan())
    extra = {
        "network",
        "uavs",
        "draw",
        "algorithm",
        "kind",
        "network_index",
        "seed",
        "instance_digest",
    }
    assert set(row) | extra == set(runner.COLUMNS)
    assert row["visited"] == 5 and row["nodes"] == 6
    assert row["feasible"] is True
    assert row["battery30_distance_m"] == pytest.approx(100 * SQRT2 / 2)
    assert [float(t) for t in row["tour_times_s"].split(";")] == pytest.approx(
        metrics.flight_times(_plan()).tolist()
    )


# -- configuration --------------------------------------------------------------------------------
SMALL = """
name = "small"
runs = 3
seed = 7
fleets = [2, 3]
algorithms = ["gb", "dp", "cv-ax"]

[budget]
distribution = "uniform"
min = 8
max = 12

[[networks]]
name = "grid"
type = "grid"
rows = 10
cols = 10
width = 1000
height = 1000

[[networks]]
name = "random"
type = "random"
nodes = 100
width = 1000
height = 1000
"""


def _write(tmp_path: Path, text: str, name: str = "exp.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_example_file_is_valid() -> None:
    exp = load_experiment(Path(__file__).parents[1] / "examples" / "experiment.toml")
    assert exp.fleets == (3, 4) and len(exp.networks) == 2
    assert Experiment.from_dict(json.loads(json.dumps(exp.to_dict()))) == exp


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("runs = 3", "runs = 0"), "runs"),
        (("fleets = [2, 3]", "fleets = [2, 2]"), "fleets"),
        (('"cv-ax"]', '"nope"]'), "unknown algorithm 'nope'"),
        (("min = 8", "min = 20"), "budget"),
        (('type = "grid"', 'type = "hex"'), "networks[0].type"),
        (("rows = 10", "rows = 10\nradius = 3"), "unknown key 'radius'"),
        (("nodes = 100", ""), "networks[1].nodes: missing"),
        (('distribution = "uniform"', 'distribution = "normal"'), "budget.distribution"),
        (("seed = 7", "seed = 7\nsped = 3"), "unknown key 'sped'"),
        (("[budget]", "[options.gb]\nfoo = 1\n[budget]"), "gb has no option 'foo'"),
        (("[budget]", "[options.p1]\nfoo = 1\n[budget]"), "not among the algorithms"),
    ],
)
def test_bad_configuration_is_named(change: tuple[str, str], message: str) -> None:
    import tomllib

    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        experiment_from_toml(tomllib.loads(SMALL.replace(*change)))


def test_cli_reports_config_errors_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, SMALL.replace("runs = 3", "runs = -1"))
    assert main(["experiment", "run", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("swarmsearch: error:") and "runs" in err and "\n" not in err
    assert main(["experiment", "run", str(tmp_path / "missing.toml"), "-o", str(tmp_path)]) == 2
    path = _write(tmp_path, "runs = [", "broken.toml")
    assert main(["experiment", "run", str(path), "-o", str(tmp_path / "o")]) == 2
    assert "not valid TOML" in capsys.readouterr().err


def test_paper_setup() -> None:
    exp = paper_experiment(runs=2, algorithms=["gb"])
    assert [n.size for n in exp.networks] == [600, 600]
    assert exp.fleets == (4, 5, 6) and exp.speed == 10.0
    assert (exp.budget_min, exp.budget_max) == (20.0, 30.0)
    grid = build_instance(exp, 0, 0, 5)
    assert grid.n == 600 and grid.source == 0 and tuple(grid.coords[0]) == (0.0, 0.0)
    assert grid.coords[:, 0].max() == 1900 and grid.coords[:, 1].max() == 2900
    assert all(20 * 60 <= b <= 30 * 60 for b in grid.budgets) and grid.n_uavs == 5


# -- seeding ---------------------------------------------------------------------------------------
def test_draws_are_reproducible_and_independent_of_the_run_count() -> None:
    import tomllib

    exp = experiment_from_toml(tomllib.loads(SMALL))
    more = experiment_from_toml(tomllib.loads(SMALL.replace("runs = 3", "runs = 50")))
    a, b = build_instance(exp, 1, 2, 3), build_instance(more, 1, 2, 3)
    assert a.digest == b.digest
    # one random network per draw, shared by the fleet sizes; budgets drawn per fleet
    assert np.array_equal(build_instance(exp, 1, 2, 2).coords, a.coords)
    assert not np.array_equal(build_instance(exp, 1, 1, 3).coords, a.coords)
    assert build_instance(exp, 1, 1, 3).budgets != a.budgets
    other_seed = Experiment.from_dict({**exp.to_dict(), "seed": 8})
    assert build_instance(other_seed, 1, 2, 3).digest != a.digest


# -- end to end ------------------------------------------------------------------------------------
def _table(outdir: Path) -> pd.DataFrame:
    raw = pd.read_csv(outdir / "raw.csv")
    return raw.drop(columns=list(runner.TIMING_COLUMNS)).sort_values(list(runner.KEY))


@pytest.fixture(scope="module")
def small_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("exp")
    config = _write(tmp, SMALL)
    outdir = tmp / "one-worker"
    code = main(
        ["experiment", "run", str(config), "-o", str(outdir), "--workers", "1", "--no-progress"]
    )
    assert code == 0
    return config, outdir


def test_run_writes_every_output(small_run: tuple[Path, Path]) -> None:
    _, outdir = small_run
    raw = pd.read_csv(outdir / "raw.csv")
    assert len(raw) == 2 * 2 * 3 * 3
    assert not raw.duplicated(list(runner.KEY)).any()
    assert set(raw["algorithm"]) == {"gb", "dp", "cv-ax"} and set(raw["draw"]) == {0, 1, 2}
    assert raw["feasible"].all() and (raw["seed"] == 7).all()
    assert ((raw["coverage"] > 0) & (raw["coverage"] <= 1)).all()
    assert np.allclose(raw["coverage"], raw["visited"] / raw["nodes"])
    summary = pd.read_csv(outdir / "summary.csv")
    assert len(summary) == 2 * 2 * 3 and (summary["runs"] == 3).all()
    config = json.loads((outdir / "config.json").read_text())
    assert config["runs"] == 3 and config["seed"] == 7
    for stem in (
        "fig6-coverage",
        "fig7a-runtime",
        "fig7b-mean-distance",
        "fig7c-battery30",
        "fig7d-battery25",
    ):
        assert (outdir / f"{stem}.png").stat().st_size > 0
        assert (outdir / f"{stem}.svg").stat().st_size > 0
    assert len(list(outdir.glob("tours-*.png"))) == 2 * 3
    report = (outdir / "report.md").read_text()
    assert "## Mean coverage (%)" in report and "fig6-coverage.png" in report


def test_rows_match_a_direct_recomputation(small_run: tuple[Path, Path]) -> None:
    config, outdir = small_run
    exp = load_experiment(config)
    raw = pd.read_csv(outdir / "raw.csv")
    row = raw[
        (raw["network"] == "random")
        & (raw["uavs"] == 3)
        & (raw["draw"] == 1)
        & (raw["algorithm"] == "dp")
    ].iloc[0]
    inst = build_instance(exp, 1, 1, 3)
    assert row["instance_digest"] == inst.digest
    tours = runner.run_task(runner.Task(exp, 1, 3, 1, ("dp",)))
    assert tours[0]["coverage"] == row["coverage"]


def test_resume_does_not_duplicate_rows(small_run: tuple[Path, Path], tmp_path: Path) -> None:
    config, outdir = small_run
    copy = tmp_path / "resumed"
    copy.mkdir()
    (copy / "config.json").write_bytes((outdir / "config.json").read_bytes())
    lines = (outdir / "raw.csv").read_text().splitlines(keepends=True)
    # header, 10 rows and half of the next one, as a hard kill would leave it
    (copy / "raw.csv").write_text("".join(lines[:11]) + lines[11][:20])
    quick = ["--no-progress", "--no-plots"]  # the figures are tested above
    code = main(["experiment", "run", str(config), "-o", str(copy), "--workers", "1", *quick])
    assert code == 0
    pd.testing.assert_frame_equal(_table(copy), _table(outdir))
    assert not list(copy.glob("*.png")) and (copy / "report.md").is_file()
    # a finished folder: nothing is run again
    before = (copy / "raw.csv").read_text()
    assert main(["experiment", "run", str(config), "-o", str(copy), *quick]) == 0
    assert (copy / "raw.csv").read_text() == before


def test_two_workers_give_the_same_table(small_run: tuple[Path, Path], tmp_path: Path) -> None:
    config, outdir = small_run
    code = main(
        [
            "experiment",
            "run",
            str(config),
            "-o",
            str(tmp_path / "two"),
            "--workers",
            "2",
            "--no-progress",
            "--no-plots",
        ]
    )
    assert code == 0
    pd.testing.assert_frame_equal(_table(tmp_path / "two"), _table(outdir))
    summary = [
        pd.read_csv(d / "summary.csv").drop(columns=["runtime_mean_s", "runtime_max_s"])
        for d in (outdir, tmp_path / "two")
    ]
    pd.testing.assert_frame_equal(*summary)


def test_a_different_configuration_is_refused(
    small_run: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, outdir = small_run
    other = _write(tmp_path, SMALL.replace("seed = 7", "seed = 8"))
    before = (outdir / "raw.csv").read_text()
    assert main(["experiment", "run", str(other), "-o", str(outdir), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "different configuration" in err and "seed" in err
    assert (outdir / "raw.csv").read_text() == before


def test_interrupt_keeps_finished_rows(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import tomllib

    exp = experiment_from_toml(tomllib.loads(SMALL.replace('"dp", "cv-ax"', '"dp"')))

    def fake_execute(client: object, tasks: list[runner.Task], on_rows: object) -> None:
        on_rows(runner.run_task(tasks[0]))  # type: ignore[operator]
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "dask_client", lambda *a, **k: contextlib.nullcontext())
    monkeypatch.setattr(runner, "execute", fake_execute)
    with pytest.raises(runner.Interrupted) as stop:
        runner.run_experiment(exp, tmp_path, progress=False)
    assert (stop.value.done, stop.value.total) == (2, exp.n_plans)
    with (tmp_path / "raw.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["network"], r["uavs"], r["draw"], r["algorithm"]) for r in rows] == [
        ("grid", "2", "0", "gb"),
        ("grid", "2", "0", "dp"),
    ]
    assert runner.read_done(tmp_path / "raw.csv") == {("grid", 2, 0, "gb"), ("grid", 2, 0, "dp")}
    assert len(runner.plan_tasks(exp, runner.read_done(tmp_path / "raw.csv"))) == 2 * 2 * 3 - 1


def test_outdir_checks(tmp_path: Path) -> None:
    exp = Experiment(
        name="t",
        networks=(Network("g", "grid", 100.0, 100.0, rows=2, cols=2),),
        fleets=(1,),
        budget_min=1.0,
        budget_max=2.0,
        speed=10.0,
        runs=1,
        seed=0,
        algorithms=("gb",),
    )
    (tmp_path / "raw.csv").write_text("x\n")
    with pytest.raises(SwarmSearchError, match=r"no config\.json"):
        runner.prepare_outdir(tmp_path, exp)
    (tmp_path / "raw.csv").unlink()
    assert runner.prepare_outdir(tmp_path, exp) == set()
    assert runner.prepare_outdir(tmp_path, exp) == set()


# -- experiment top: checked before Dask, -o like every command, no bar without a terminal ------
def _tiny_top(folder: Path) -> Path:
    """Two small TOP files (start (0,0), end (0,0), tmax 30, speed 1) and their references."""
    folder.mkdir()
    points = [(0, 0, 0), (3, 4, 10), (6, 8, 5), (-5, 0, 7), (20, 20, 9), (0, 0, 0)]
    for name, paths in (("p1.2.a.txt", 2), ("p1.3.a.txt", 3)):
        lines = [f"n {len(points)}", f"m {paths}", "tmax 30"]
        lines += [f"{x}\t{y}\t{s}" for x, y, s in points]
        (folder / name).write_text("\n".join(lines) + "\n")
    (folder / "reference-scores.txt").write_text("p1.2.a.txt 22\np1.3.a.txt 22\n")
    return folder


def test_experiment_top_refuses_bad_requests_before_dask(tmp_path, capsys):
    bench = _tiny_top(tmp_path / "top")
    out = tmp_path / "out"
    code = main(["experiment", "top", "--benchmarks", str(bench), "-a", "gb",
                 "--time-limit", "1", "-o", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "gb does not take a time limit" in err
    assert not out.exists()
    code = main(["experiment", "top", "--benchmarks", str(tmp_path / "none"), "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "no TOP benchmark folder" in err
    assert not out.exists()


def test_experiment_top_runs_with_o_and_draws_no_bar_off_a_terminal(tmp_path, capsys):
    bench = _tiny_top(tmp_path / "top")
    for flag, out in (("-o", tmp_path / "a"), ("--outdir", tmp_path / "b")):
        code = main(["experiment", "top", "--benchmarks", str(bench), "-a", "gb", flag, str(out)])
        printed = capsys.readouterr()
        assert code == 0, printed.err
        assert "top:" not in printed.err and "it/s" not in printed.err  # no progress bar
        with (out / "results.csv").open() as f:
            rows = list(csv.DictReader(f))
        assert sorted(r["instance"] for r in rows) == ["p1.2.a.txt", "p1.3.a.txt"]
        # the 2-path instance: gb's score is checked independently by Plan
        assert all(r["feasible"] == "True" for r in rows)


def test_experiment_top_default_folder_does_not_depend_on_the_current_folder(tmp_path, monkeypatch):
    from swarmsearch.experiments import top

    monkeypatch.delenv(top.ENV_DIR, raising=False)
    monkeypatch.chdir(tmp_path)
    expected = Path(top.__file__).resolve().parents[4] / "shared" / "benchmarks" / "top"
    assert top.benchmark_dir(None) == expected
    monkeypatch.setenv(top.ENV_DIR, str(tmp_path))
    assert top.benchmark_dir(None) == tmp_path


# -- the report states every divergence from the paper it measures -----------------------------
DOCS = Path(__file__).resolve().parents[1] / "docs" / "paper-experiment"


def test_the_report_states_that_fig7_low_battery_is_not_reproduced():
    from swarmsearch.experiments.report import _comparison_section, divergences
    from swarmsearch.experiments.scenario import paper_experiment

    summary = pd.read_csv(DOCS / "summary.csv")
    exp = paper_experiment(runs=100)
    text = "\n".join(divergences(summary, exp))
    assert "Fig. 7c/7d, low battery: NOT reproduced" in text
    assert "grid, 5 UAVs, 30 %: GB 2307 m, DP 2510 m (DP/GB 1.09)" in text
    assert "Fig. 6, random, cv-opt, 5 UAVs: not reproduced" in text
    assert "Fig. 6, grid, gb" not in text  # -1.5 pp: under the 2 pp threshold
    section = "\n".join(_comparison_section(summary, exp))
    assert "<!--" not in section  # no placeholder left for a person to fill in
    # the committed report carries the same generated list
    assert text in (DOCS / "report.md").read_text()


def test_a_reproduced_low_battery_finding_is_called_reproduced():
    from swarmsearch.experiments.report import low_battery_comparison

    rows = []
    for alg, d30, d25 in (("gb", 2000.0, 1800.0), ("dp", 1000.0, 950.0)):
        cell = {"network": "grid", "uavs": 5, "algorithm": alg, "runs": 10}
        rows.append({**cell, "battery30_distance_mean_m": d30, "battery25_distance_mean_m": d25})
    found = low_battery_comparison(pd.DataFrame(rows))
    assert [(b["threshold"], round(b["ratio"], 3), b["reproduced"]) for b in found] == [
        (30, 0.5, True),
        (25, 0.528, True),
    ]
    rows[1]["battery30_distance_mean_m"] = 2100.0
    found = low_battery_comparison(pd.DataFrame(rows))
    assert [b["reproduced"] for b in found] == [False, True]


def test_ctrl_c_as_the_experiment_starts_ends_in_one_line_and_130(tmp_path):
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-m", "swarmsearch", "experiment", "paper", "--runs", "50",
         "--workers", "1", "--algorithms", "gb,dp", "-o", str(tmp_path / "out")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert "plans ->" in proc.stdout.readline()  # started: Dask is being imported or started
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    # "swarmsearch: interrupted", with what was kept if the first plans were done
    assert err.count("\n") == 1 and err.startswith("swarmsearch: interrupted"), err
