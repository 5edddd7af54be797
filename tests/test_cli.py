from __future__ import annotations

import importlib.metadata
import json
import subprocess
import sys
from pathlib import Path

import pytest

from swarmsearch import Instance, Plan
from swarmsearch.cli import main


def run(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_generate_plan_plot(tmp_path, capsys):
    inst_path, plan_path = tmp_path / "i.json", tmp_path / "p.json"
    code, out, _ = run(
        [
            "generate",
            "grid",
            "--rows",
            "8",
            "--cols",
            "9",
            "--uavs",
            "3",
            "--seed",
            "4",
            "-o",
            str(inst_path),
        ],
        capsys,
    )
    assert code == 0 and "72 nodes" in out
    inst = Instance.load(inst_path)
    assert inst.n == 72 and inst.n_uavs == 3
    code, out, _ = run(
        [
            "plan",
            str(inst_path),
            "--algorithm",
            "dp",
            "-o",
            str(plan_path),
            "--plot",
            str(tmp_path / "p.png"),
        ],
        capsys,
    )
    assert code == 0
    plan = Plan.load(plan_path)
    assert plan.algorithm == "dp" and plan.is_feasible()
    # the table shows one row per UAV and the coverage line
    assert f"coverage {plan.coverage:.1%}" in out
    assert len([ln for ln in out.splitlines() if ln.strip()[:1].isdigit()]) == 3
    assert (tmp_path / "p.png").stat().st_size > 1000
    code, _, _ = run(
        ["plot", str(inst_path), str(plan_path), "-o", str(tmp_path / "q.svg")], capsys
    )
    assert code == 0 and (tmp_path / "q.svg").read_text().lstrip().startswith("<?xml")


def test_demo_writes_four_plots(tmp_path, capsys):
    code, out, _ = run(["demo", "-o", str(tmp_path / "d")], capsys)
    assert code == 0
    for name in ("cv-opt", "cv-ax", "gb", "dp"):
        assert (tmp_path / "d" / f"plan-{name}.png").exists()
        assert name in out
        assert Plan.load(tmp_path / "d" / f"plan-{name}.json").is_feasible()


BAD_INSTANCES = {
    "malformed.json": ('{"nodes": [[0, 0]', "not valid JSON"),
    "negative.json": (
        json.dumps({"nodes": [[0, 0], [1, 1]], "source": 0, "speed": 1, "budgets": [-3]}),
        "budgets[0]",
    ),
    "source.json": (
        json.dumps({"nodes": [[0, 0]], "source": 4, "speed": 1, "budgets": [3]}),
        "source",
    ),
    "empty.json": (json.dumps({"nodes": [], "source": 0, "speed": 1, "budgets": [3]}), "nodes"),
    "list.json": ("[1, 2]", "JSON object"),
}


@pytest.mark.parametrize("name", sorted(BAD_INSTANCES))
def test_bad_input_gives_one_line_and_keeps_old_output(tmp_path, capsys, name):
    text, needle = BAD_INSTANCES[name]
    bad = tmp_path / name
    bad.write_text(text)
    out_file = tmp_path / "plan.json"
    out_file.write_text("precious")
    code, _, err = run(["plan", str(bad), "-o", str(out_file)], capsys)
    assert code == 2
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err
    assert out_file.read_text() == "precious"


def test_usage_errors(tmp_path, capsys):
    inst = tmp_path / "i.json"
    main(["generate", "random", "--nodes", "20", "-o", str(inst)])
    capsys.readouterr()
    code, _, err = run(
        ["plan", str(tmp_path / "missing.json"), "-o", str(tmp_path / "p.json")], capsys
    )
    assert code == 2 and "no such file" in err
    code, _, err = run(["plan", str(inst), "-o", str(tmp_path / "p.txt")], capsys)
    assert code == 2 and ".json" in err
    code, _, err = run(
        ["plan", str(inst), "-a", "gb", "--time-limit", "3", "-o", str(tmp_path / "p.json")], capsys
    )
    assert code == 2 and "time limit" in err
    code, _, err = run(["plot", str(inst), str(inst), "-o", str(tmp_path / "x.png")], capsys)
    assert code == 2 and "tours" in err
    plan = tmp_path / "p.json"
    assert main(["plan", str(inst), "-o", str(plan)]) == 0
    capsys.readouterr()
    code, _, err = run(["plot", str(inst), str(plan), "-o", str(tmp_path)], capsys)
    assert code == 2 and err.count("\n") == 1 and "is a folder" in err
    code, _, err = run(["plot", str(inst), str(plan), "-o", str(tmp_path / "no" / "x.png")], capsys)
    assert code == 0 and (tmp_path / "no" / "x.png").stat().st_size > 1000  # folder made
    with pytest.raises(SystemExit) as info:
        main(["plan", str(inst), "-a", "nope", "-o", str(tmp_path / "p.json")])
    assert info.value.code == 2
    with pytest.raises(SystemExit):
        main(["generate", "grid", "--uavs", "0", "-o", str(inst)])


def test_console_script_runs_without_traceback(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    proc = subprocess.run(
        [sys.executable, "-m", "swarmsearch.cli", "plan", str(bad), "-o", str(tmp_path / "p.json")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr.startswith("swarmsearch: error:") and "Traceback" not in proc.stderr


# -- one-line errors, exit codes and atomic outputs (issue 17) ---------------------------------
def one_error_line(err: str) -> str:
    """The one stderr line of a failed command (fails the test if there are more)."""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture
def small_instance(tmp_path) -> Path:
    path = tmp_path / "small.json"
    assert main(["generate", "grid", "--rows", "5", "--cols", "5", "-o", str(path)]) == 0
    return path


ARG_ERRORS = {
    "no command": [],
    "missing args": ["plan"],
    "bad choice": ["plan", "x.json", "-a", "nope", "-o", "p.json"],
    "bad number": ["generate", "grid", "--uavs", "0", "-o", "i.json"],
    "not a number": ["plan", "x.json", "--time-limit", "abc", "-o", "p.json"],
    "unknown option": ["plan", "x.json", "-o", "p.json", "--frobnicate"],
    "experiment": ["experiment", "top", "--algorithm", "nope", "-o", "out"],
    "experiment workers": ["experiment", "top", "--workers", "0", "-o", "out"],
    "serve port": ["serve", "--port", "70000"],
}


@pytest.mark.parametrize("case", sorted(ARG_ERRORS))
def test_argument_errors_are_one_line_and_exit_2(case, capsys):
    with pytest.raises(SystemExit) as info:
        main(ARG_ERRORS[case])
    assert info.value.code == 2
    out, err = capsys.readouterr()
    line = one_error_line(err)
    assert out == ""
    assert line.startswith("swarmsearch") and ": error: " in line and "--help)" in line


def test_version_and_help(capsys):
    import swarmsearch

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"swarmsearch {swarmsearch.__version__}"
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0 and "--version" in capsys.readouterr().out


#: Modules that `swarmsearch --help` / `--version` (and `import swarmsearch`) must not load.
HEAVY = ("numpy", "numba", "highspy", "rustworkx", "scipy", "matplotlib", "dask", "pandas",
         "fastapi", "sqlalchemy", "shapely", "pyproj", "networkx", "uvicorn", "tqdm")  # fmt: skip


@pytest.mark.parametrize("argv", [[], ["--help"], ["--version"], ["plan", "--help"]])
def test_start_up_loads_no_heavy_module(argv):
    code = (
        "import sys\n"
        "from swarmsearch.cli import main\n"
        "if sys.argv[1:]:\n"
        "    try:\n"
        "        main(sys.argv[1:])\n"
        "    except SystemExit:\n"
        "        pass\n"
        f"print('loaded:', ','.join(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, *argv], capture_output=True, text=True, check=True
    )
    assert proc.stdout.splitlines()[-1] == "loaded: ", proc.stdout


def test_plot_to_a_folder_fails_before_writing_the_plan(tmp_path, capsys, small_instance):
    out = tmp_path / "plan.json"
    code, _, err = run(
        ["plan", str(small_instance), "-o", str(out), "--plot", str(tmp_path)], capsys
    )
    assert code == 2 and "is a folder" in one_error_line(err)
    assert not out.exists()
    out.write_text("precious")
    code, _, err = run(
        ["plan", str(small_instance), "-o", str(out), "--plot", str(tmp_path / "p.pdf")], capsys
    )
    assert code == 2 and ".png or .svg" in one_error_line(err)
    assert out.read_text() == "precious"


def test_a_failed_plot_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    import matplotlib.figure

    from swarmsearch import generators, plan
    from swarmsearch.errors import SwarmSearchError
    from swarmsearch.plotting import save_plan_figure

    target = tmp_path / "plan.png"
    target.write_bytes(b"old picture")

    def broken(self, fname, **kwargs):
        fname.write(b"half a picture")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", broken)
    result = plan(generators.grid(4, 4, 300, 300, rng=0), "gb")
    with pytest.raises(SwarmSearchError, match="No space left"):
        save_plan_figure(result, str(target))
    assert target.read_bytes() == b"old picture"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.png"]


def test_a_plan_file_given_as_the_instance_is_replanned(tmp_path, capsys, small_instance):
    first, second = tmp_path / "first.json", tmp_path / "second.json"
    assert main(["plan", str(small_instance), "-a", "gb", "-o", str(first)]) == 0
    capsys.readouterr()
    code, out, err = run(["plan", str(first), "-a", "dp", "-o", str(second)], capsys)
    assert code == 0 and err == ""
    assert f"{first} is a plan (by gb)" in out
    again = Plan.load(second)
    assert again.algorithm == "dp"
    assert again.instance.digest == Instance.load(small_instance).digest
    # plot takes the plan alone (it embeds its instance)
    code, _, _ = run(["plot", str(second), "-o", str(tmp_path / "p.svg")], capsys)
    assert code == 0 and (tmp_path / "p.svg").exists()


def test_exact_status_line():
    from swarmsearch.cli import format_exact_status

    open_gap = {"model": "p3", "status": "time limit", "objective": 7.0, "bound": 30.03,
                "gap": 3.29}  # fmt: skip
    line = format_exact_status(open_gap)
    assert "P3 status: time limit" in line and "objective 7" in line and "bound 30.03" in line
    assert "gap 329.0%" in line and "NOT proven" in line
    closed = {"model": "p1", "status": "optimal", "objective": 812.5, "bound": 812.5, "gap": 0.0}
    line = format_exact_status(closed)
    assert "objective 812.5 s" in line and "gap 0.0%" in line and "proven optimal" in line
    assert "NOT" not in line
    assert "no bound" in format_exact_status({"model": "p3", "status": "time limit"})
    assert format_exact_status({"tour_checks": 3}) is None


def test_plan_prints_an_exact_model_status_that_matches_the_plan(tmp_path, capsys):
    import numpy as np

    from swarmsearch.experiments.optimality import scaled_instance

    inst_path, out = tmp_path / "i.json", tmp_path / "p.json"
    scaled_instance(12, 2, np.random.default_rng(3), 0.5).save(inst_path)
    code, printed, _ = run(
        ["plan", str(inst_path), "-a", "p3", "--time-limit", "20", "-o", str(out)], capsys
    )
    info = Plan.load(out).info
    assert code == 0
    status_line = next(ln for ln in printed.splitlines() if ln.startswith("P3 status:"))
    assert f"P3 status: {info['status']}" in status_line
    if info["status"] == "optimal":
        assert "proven optimal" in status_line
    else:
        assert "NOT proven" in status_line
    if info["gap"] is not None:
        assert f"gap {info['gap']:.1%}" in status_line


def test_messages_number_uavs_from_1():
    from swarmsearch import InfeasibleError, generators, plan

    inst = generators.grid(3, 3, 200, 200, n_uavs=2, budget_min=10, budget_max=10, rng=0)
    bad = Plan(inst, [[inst.source, inst.source], [1, inst.source]])
    assert bad.violations() == [f"UAV 2: starts at node 1, not at its start node {inst.starts[1]}"]
    far = inst.replace(starts=[inst.source, 8], budgets=[600.0, 1.0])
    with pytest.raises(InfeasibleError, match=r"^UAV 2 cannot fly home"):
        plan(far, "gb")


def test_export_choices_are_the_export_formats():
    from swarmsearch.export import FORMATS
    from swarmsearch.geocli import EXPORT_FORMATS

    assert tuple(FORMATS) == EXPORT_FORMATS


def test_too_large_for_cv_opt_names_planners_that_fit(tmp_path, capsys):
    from swarmsearch import generators
    from swarmsearch.planners.christofides import CV_OPT_MAX_NODES

    path = tmp_path / "big.json"
    generators.random(CV_OPT_MAX_NODES + 1, rng=0).save(path)
    code, _, err = run(["plan", str(path), "-a", "cv-opt", "-o", str(tmp_path / "p.json")], capsys)
    line = one_error_line(err)
    assert code == 2 and f"limited to {CV_OPT_MAX_NODES} nodes" in line
    assert "gb or dp or swarm" in line
    assert not (tmp_path / "p.json").exists()


# -- serve: checks before the database is touched -----------------------------------------------
def test_serve_on_a_busy_port_fails_before_touching_the_database(tmp_path, capsys):
    import socket

    db = tmp_path / "c2.db"
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        code, out, err = run(["serve", "--port", str(port), "--db", str(db)], capsys)
    assert code == 2 and f"cannot listen on 127.0.0.1:{port}" in one_error_line(err)
    assert out == "" and not db.exists()


def _free_tcp_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_serve_database_errors_are_one_line(tmp_path, capsys):
    code, out, err = run(
        ["serve", "--port", str(_free_tcp_port()), "--db", str(tmp_path / "no" / "c2.db")],
        capsys,
    )
    line = one_error_line(err)
    assert code == 2 and "--db" in line and "Background on this error" not in line
    assert out == ""


def test_serve_postgresql_without_its_driver_says_what_to_install(capsys):
    import importlib.util

    if importlib.util.find_spec("psycopg") is not None:
        pytest.skip("psycopg is installed here")
    url = "postgresql://search:secret@127.0.0.1:1/c2"
    code, out, err = run(["serve", "--port", str(_free_tcp_port()), "--db", url], capsys)
    line = one_error_line(err)
    assert code == 2 and "pip install 'psycopg[binary]'" in line
    assert "secret" not in line and out == ""


# -- Ctrl-C -------------------------------------------------------------------------------------
def _interrupt(argv, stream_name, marker, cwd, signum=None):
    """Start the CLI, wait until ``marker`` appears on its stdout/stderr, send SIGINT
    (or ``signum``)."""
    import signal

    proc = subprocess.Popen(
        [sys.executable, "-m", "swarmsearch", *argv],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    stream = proc.stdout if stream_name == "out" else proc.stderr
    seen = []
    for line in stream:
        seen.append(line)
        if marker in line:
            break
    proc.send_signal(signal.SIGINT if signum is None else signum)
    out, err = proc.communicate(timeout=120)
    return proc.returncode, "".join(seen), err if stream_name == "err" else out, err


def test_ctrl_c_while_planning_exits_130_in_one_line(tmp_path):
    # budgets far too short to cover the grid: swarm runs until its time limit (10 min)
    # unless interrupted, so the signal cannot arrive after the plan is done
    inst = tmp_path / "i.json"
    args = ["--uavs", "2", "--budget-min", "3", "--budget-max", "3", "-o", str(inst)]
    assert main(["generate", "grid", *args]) == 0
    code, seen, rest, _ = _interrupt(
        ["-v", "plan", str(inst), "-a", "swarm", "--time-limit", "600", "-o", "p.json"],
        "err",
        "planning swarm",
        tmp_path,
    )
    assert "planning swarm" in seen
    assert code == 130 and rest == "swarmsearch: interrupted\n"
    assert not (tmp_path / "p.json").exists()


def test_ctrl_c_while_the_command_line_loads_exits_130_in_one_line(tmp_path):
    # the console script's entry imports swarmsearch.cli inside its guard: a Ctrl-C that
    # lands during that import (made certain here) ends in one line, not a traceback
    code = (
        "import builtins, sys\n"
        "real = builtins.__import__\n"
        "def interrupted(name, *a, **k):\n"
        "    if name == 'swarmsearch.cli':\n"
        "        raise KeyboardInterrupt\n"
        "    return real(name, *a, **k)\n"
        "builtins.__import__ = interrupted\n"
        "from swarmsearch._entry import main\n"
        "sys.exit(main())\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=60
    )
    assert (done.returncode, done.stdout, done.stderr) == (130, "", "swarmsearch: interrupted\n")
    # and the installed command goes through that entry
    scripts = importlib.metadata.entry_points(group="console_scripts")
    assert [e.value for e in scripts if e.name == "swarmsearch"] == ["swarmsearch._entry:main"]


def test_ctrl_c_stops_the_server_with_130_in_one_line(tmp_path):
    port = _free_tcp_port()
    code, seen, _, err = _interrupt(
        ["serve", "--port", str(port), "--db", "c2.db", "--sim", "1"], "out", "C2 on", tmp_path
    )
    assert "C2 on http://127.0.0.1" in seen
    assert code == 130 and err == "swarmsearch: interrupted\n"


def test_sigterm_stops_the_server_cleanly(tmp_path):
    # systemd's or docker's stop: the missions and the database are closed (the process
    # pool too: no leaked semaphores), exit 0, one line
    import signal

    port = _free_tcp_port()
    code, _, rest, err = _interrupt(
        ["serve", "--port", str(port), "--db", "c2.db", "--sim", "1"],
        "out",
        "C2 on",
        tmp_path,
        signal.SIGTERM,
    )
    assert code == 0 and err == "", err
    assert rest == "swarmsearch C2: stopped (SIGTERM), missions and database closed\n"


def test_plan_objective_and_options(tmp_path, capsys):
    inst_path, plan_path = tmp_path / "i.json", tmp_path / "p.json"
    gen = ["generate", "random", "--nodes", "40", "--uavs", "2", "--budget-min", "4"]
    assert run([*gen, "--budget-max", "5", "-o", str(inst_path)], capsys)[0] == 0
    argv = ["plan", str(inst_path), "-a", "swarm", "-o", str(plan_path)]
    code, out, _ = run([*argv, "--objective", "coverage", "--option", "iterations=16"], capsys)
    assert code == 0
    plan = Plan.load(plan_path)
    assert plan.info["objective"] == "coverage"
    assert plan.info["iterations"] == 16 * plan.info["workers"]  # per search chain
    assert f"makespan (last waypoint seen) {plan.last_sight / 60:.2f} min" in out
    assert f"latency (mean time to first sight) {plan.latency / 60:.2f} min" in out
    plan_path.unlink()
    for bad, why in [
        (["--option", "depth=3"], "swarm has no such option"),
        (["--option", "iterations"], "must be KEY=VALUE"),
        (["--option", "iterations=[1]"], "single value"),
        (["--option", "iterations=Infinity"], "finite"),
        (["--option", "progress=1"], "no such option"),
        (["--option", "iterations=1.5"], "iterations"),
        (["--objective", "fastest"], "objective"),
    ]:
        code, _, err = run([*argv, *bad], capsys)
        assert code == 2 and why in err and "Traceback" not in err, (bad, err)
        assert not plan_path.exists()
    code, _, err = run(["plan", str(inst_path), "-a", "gb", "--objective", "latency", "-o",
                        str(plan_path)], capsys)  # fmt: skip
    assert code == 2 and "gb has no such option" in err


def test_warmup(capsys):
    code, out, _ = run(["warmup"], capsys)
    assert code == 0 and "swarm kernels ready" in out


def test_declared_options_match_the_planners():
    import swarmsearch
    from swarmsearch.options import _API_ONLY_OPTIONS, DECLARED_OPTIONS

    settable = {
        name: tuple(o for o in spec.options if o not in _API_ONLY_OPTIONS)
        for name, spec in swarmsearch.available_planners().items()
        if any(o not in _API_ONLY_OPTIONS for o in spec.options)
    }
    assert settable == DECLARED_OPTIONS
