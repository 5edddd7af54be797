from __future__ import annotations

import json
import subprocess
import sys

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


def test_plan_reads_a_top_file(tmp_path, capsys, top_dir):
    code, out, _ = run(
        ["plan", str(top_dir / "p2.3.c.txt"), "-a", "gb", "-o", str(tmp_path / "p.json")], capsys
    )
    assert code == 0 and "score" in out
    plan = Plan.load(tmp_path / "p.json")
    assert all(t[0] == 0 and t[-1] == plan.instance.n - 1 for t in plan.tours)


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
    code, _, err = run(["plot", str(inst), str(plan), "-o", str(tmp_path / "no" / "x.png")], capsys)
    assert code == 1 and err.count("\n") == 1 and "Traceback" not in err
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


def test_plan_objective_and_options(tmp_path, capsys):
    inst_path, plan_path = tmp_path / "i.json", tmp_path / "p.json"
    gen = ["generate", "random", "--nodes", "40", "--uavs", "2", "--budget-min", "4"]
    assert run([*gen, "--budget-max", "5", "-o", str(inst_path)], capsys)[0] == 0
    argv = ["plan", str(inst_path), "-a", "swarm", "-o", str(plan_path)]
    code, out, _ = run([*argv, "--objective", "coverage", "--option", "iterations=16"], capsys)
    assert code == 0
    plan = Plan.load(plan_path)
    assert plan.info["objective"] == "coverage" and plan.info["iterations"] == 16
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
