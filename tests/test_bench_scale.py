"""The scale benchmark's quick run, end to end: files written, every plan checked and re-checked."""

from __future__ import annotations

import csv
import json
import subprocess
from pathlib import Path

import pytest

import bench_scale as bs
from benchsupport import committed_results, run_bench
from needs import need_module
from reference import independent_violations


def _run(*argv: str) -> subprocess.CompletedProcess:
    return run_bench("bench_scale.py", *argv)


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> Path:
    need_module("pyvrp", "the baseline of the benchmark")
    out = tmp_path_factory.mktemp("scale")
    proc = _run("--quick", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    for name in ("scale.csv", "scale-tours.json", "scale.md"):
        assert f"wrote {out / name}" in proc.stdout
    return out


def _runs() -> list[str]:
    return [bs.key("pyvrp", bs.QUICK_LIMIT), bs.key("swarm", bs.QUICK_LIMIT)]


def test_the_quick_run_checks_every_plan_and_its_figures_are_the_tours(quick):
    rows = list(csv.DictReader((quick / "scale.csv").open(encoding="utf-8")))
    tours = json.loads((quick / "scale-tours.json").read_text(encoding="utf-8"))["instances"]
    assert [r["instance"] for r in rows] == bs.QUICK
    for r in rows:
        inst = bs.make_instance(r["instance"])
        assert tours[r["instance"]]["digest"] == inst.digest
        assert sorted(tours[r["instance"]]["plans"]) == sorted(_runs())
        best = 0.0
        for k in _runs():
            assert r[k + "_checked"] == "True"
            plan_tours = tours[r["instance"]]["plans"][k]
            bad = independent_violations(inst, plan_tours)
            assert int(r[k + "_violations"]) == 0 and bad == [], (k, bad)
            # unit scores: the score is the number of distinct nodes visited (not the source)
            visited = {v for t in plan_tours for v in t} - {inst.source}
            assert float(r[k]) == len(visited) > 0, k
            assert 0 < float(r[k + "_s"]) < 600
            best = max(best, len(visited))
        assert float(r["coverage"]) == pytest.approx(best / (inst.n - 1), abs=1e-4)
        assert 0 <= float(r["load"]) < 1000 and 0 < float(r["peak_gib"]) < 24
        swarm = bs.key("swarm", bs.QUICK_LIMIT)
        # a fallback to GB's plan (set-up too slow for the limit) is said, and searched nothing
        if r[swarm + "_set_up"]:
            assert "too short" in r[swarm + "_set_up"] and r[swarm + "_iterations"] == "0"
        else:
            # (region by region the first best-so-far is GB's plan, a few ms in: 0.0 s)
            assert int(r[swarm + "_iterations"]) >= 0 and float(r[swarm + "_first_s"]) >= 0


def test_the_quick_report_states_the_target_and_the_checks(quick):
    text = (quick / "scale.md").read_text(encoding="utf-8")
    rows = list(csv.DictReader((quick / "scale.csv").open(encoding="utf-8")))
    assert text.startswith("# swarm at 2,000-10,000 nodes")
    assert f"- plans checked: {len(_runs()) * len(rows)}, infeasible: 0" in text
    for r in rows:
        assert f"| {r['instance']} | {r['nodes']} | {r['uavs']} |" in text


def test_the_instances_follow_the_budget_rule():
    # budget = fraction of the nearest-neighbour tour (bench_clustered's), shared by the UAVs
    from bench_clustered import nn_tour_length

    name, _, nodes, uavs, fraction, _ = bs.INSTANCES[0]
    inst = bs.make_instance(name)
    assert inst.n == nodes and inst.n_uavs == uavs and inst.speed == 10.0
    tour = nn_tour_length(inst.coords, inst.source) / inst.speed
    assert inst.budgets == pytest.approx([fraction * tour / uavs] * uavs)
    assert inst.scores[inst.source] == 0 and set(inst.scores[1:]) == {1.0}
    assert {n for _, _, n, *_ in bs.INSTANCES} == {2000, 5000, 10_000}


def test_write_is_refused_for_the_quick_run_and_unknown_names_in_one_line():
    committed = committed_results("scale.md", "scale.csv", "scale-tours.json")
    proc = _run("--quick", "--write")
    assert proc.returncode == 2 and "--quick leaves a part out" in proc.stderr
    assert "Traceback" not in proc.stderr
    proc = _run("--only", "nowhere-1", "--out", "/nonexistent/never")
    assert proc.returncode == 2 and "unknown instance nowhere-1" in proc.stderr
    assert "Traceback" not in proc.stderr
    after = committed_results("scale.md", "scale.csv", "scale-tours.json")
    assert after == committed
