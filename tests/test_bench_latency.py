"""The latency benchmark's quick run: every plan feasible, every latency recomputable."""

from __future__ import annotations

import csv
import importlib.util
import itertools
import json
import math
import subprocess
from pathlib import Path

import pytest

import bench_latency as bl
from benchsupport import committed_results, run_bench
from needs import CI, unavailable
from reference import independent_violations, leg_time


def _run(*argv: str) -> subprocess.CompletedProcess:
    return run_bench("bench_latency.py", *argv)


def latency(inst, tours) -> float:
    """Score-weighted mean first-sight time, from the instance's times stated plainly.

    UAV ``k`` takes off (``takeoff_time[k]``), flies the legs in the wind
    (:func:`reference.leg_time`) and spends ``waypoint_time`` at every arrival at a node
    that is not the source and not the node it just left, before flying on.
    """
    s = inst.source
    seen: dict[int, float] = {}
    for k, tour in enumerate(tours):
        if all(v == s for v in tour):
            continue  # stays home
        clock = inst.takeoff_time[k]
        for a, b in itertools.pairwise(tour):
            clock += leg_time(inst, k, a, b)
            seen[b] = min(seen.get(b, math.inf), clock)
            if b != s and b != a:
                clock += inst.waypoint_time
    fixed = {s, *inst.starts}
    nodes = [v for v in seen if v not in fixed]
    weights = [float(inst.scores[v]) for v in nodes]
    return math.fsum(w * seen[v] for w, v in zip(weights, nodes)) / math.fsum(weights)


def _present(method: str) -> bool:
    if importlib.util.find_spec(method) is not None:
        return True
    if CI:
        unavailable(f"{method} is not installed")
    return False


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("latency")
    proc = _run("--quick", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert f"wrote {out / 'latency.md'}" in proc.stdout
    return out


def test_the_quick_run_plans_every_instance_with_every_planner_and_all_are_feasible(quick):
    rows = list(csv.DictReader((quick / "latency.csv").open(encoding="utf-8")))
    tours = json.loads((quick / "latency-tours.json").read_text(encoding="utf-8"))
    baselines = [b for b in bl.BASELINES if _present(b)]
    expected = [f"swarm-{o}@1" for o in bl.OBJECTIVES] + [f"{b}@1" for b in baselines]
    for spec in bl.QUICK:
        runs = [r["run"] for r in rows if r["instance"] == spec.name]
        assert sorted(runs) == sorted(expected)
        inst = bl.make_instance(spec)
        assert tours["instances"][spec.name]["digest"] == inst.digest
        assert sorted(tours["instances"][spec.name]["plans"]) == sorted(expected)
    assert all(r["feasible"] == "True" and r["problem"] == "" for r in rows)
    for r in rows:
        plan_tours = tours["instances"][r["instance"]]["plans"][r["run"]]
        inst = bl.make_instance(next(s for s in bl.QUICK if s.name == r["instance"]))
        assert independent_violations(inst, plan_tours) == []
    text = (quick / "latency.md").read_text(encoding="utf-8")
    assert text.startswith("# Latency") and "load average at start: " in text
    assert "**NO**" not in text


def test_every_reported_latency_is_the_one_recomputed_from_the_tours(quick):
    rows = list(csv.DictReader((quick / "latency.csv").open(encoding="utf-8")))
    tours = json.loads((quick / "latency-tours.json").read_text(encoding="utf-8"))
    checked = 0
    for spec in bl.QUICK:
        inst = bl.make_instance(spec)
        for r in (r for r in rows if r["instance"] == spec.name):
            plan_tours = tours["instances"][spec.name]["plans"][r["run"]]
            mine = latency(inst, plan_tours)
            assert float(r["latency_s"]) == pytest.approx(mine, rel=1e-6), (spec.name, r["run"])
            assert 0 <= float(r["load"]) < 1000
            checked += 1
    assert checked == len(rows) >= 2 * len(bl.OBJECTIVES)


def test_the_latency_check_sees_waypoint_overheads_and_take_off():
    # the quick grid has the flight model: one tour [s, a, b, s] by hand
    inst = bl.make_instance(bl.QUICK[1])
    assert inst.waypoint_time > 0 and inst.takeoff_time[0] > 0 and any(inst.wind)
    s, a, b = inst.source, 1, 2
    tours = [[s, a, b, s]] + [[s, s]] * (inst.n_uavs - 1)
    t_a = inst.takeoff_time[0] + leg_time(inst, 0, s, a)
    t_b = t_a + inst.waypoint_time + leg_time(inst, 0, a, b)
    w_a, w_b = inst.scores[a], inst.scores[b]
    assert latency(inst, tours) == pytest.approx((w_a * t_a + w_b * t_b) / (w_a + w_b))


def test_the_latency_row_is_swarms_default_objective():
    # the benchmark runs no separate "default" row: plan(instance, "swarm") is latency
    from swarmsearch.planners import plan

    inst = bl.make_instance(bl.QUICK[0])
    assert plan(inst, "swarm", rng=0, iterations=2).info["objective"] == "latency"


def test_write_is_refused_for_the_quick_run():
    committed = committed_results("latency.md", "latency.csv", "latency-tours.json")
    proc = _run("--quick", "--write")
    assert proc.returncode == 2 and "--quick leaves a part out" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("bench_latency.py: error: --write")
    after = committed_results("latency.md", "latency.csv", "latency-tours.json")
    assert after == committed
