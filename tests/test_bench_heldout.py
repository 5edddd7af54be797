"""The held-out 600-node benchmark: its fields, its own plan check, and its quick run."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import bench_heldout as bh
from bench_clustered import nn_tour_length
from benchsupport import run_bench
from needs import need_module
from reference import independent_violations


@pytest.mark.parametrize("entry", bh.INSTANCES, ids=[i[0] for i in bh.INSTANCES])
def test_every_field_has_its_nodes_and_the_budget_rule(entry):
    _, layout, uavs, fraction, seed = entry
    inst = bh.make_instance(layout, uavs, fraction, seed)
    assert inst.n == bh.NODES and inst.n_uavs == uavs and np.isfinite(inst.coords).all()
    assert len(np.unique(inst.coords, axis=0)) == inst.n  # no two waypoints at one place
    share = fraction * nn_tour_length(inst.coords, 0) / bh.SPEED / uavs
    assert inst.budgets == pytest.approx([share] * uavs)
    assert inst.scores[0] == 0 and (inst.scores[1:] == 1).all()
    if layout == "centre":
        assert inst.coords[0] == pytest.approx([bh.SIDE / 2, bh.SIDE / 2])
    else:  # off the corner of the field's bounding box
        assert (inst.coords[0] < inst.coords[1:].min(axis=0)).all()


def test_the_layouts_differ_in_shape():
    rng = np.random.default_rng(0)
    spans = {}
    for layout, make in bh.LAYOUTS.items():
        pts = make(599, rng)
        assert pts.shape == (599, 2)
        spans[layout] = np.ptp(pts, axis=0)
    assert spans["strip"][0] > 4 * spans["strip"][1]  # 6:1
    ring = bh.ring(599, rng) - bh.SIDE / 2
    radii = np.hypot(*ring.T)
    assert radii.min() >= 0.3 * bh.SIDE - 1e-6 and radii.max() <= 0.5 * bh.SIDE + 1e-6


def test_its_plan_check_finds_each_fault():
    inst = bh.make_instance("ring", 3, 0.55, 201)
    s = inst.source
    assert bh.retimed_violations(inst, [[s, 1, 2, s], [s, 3, s], [s, s]]) == []
    assert "visited twice" in bh.retimed_violations(inst, [[s, 1, s], [s, 1, s], [s, s]])[0]
    assert "start and end" in bh.retimed_violations(inst, [[1, 2, s], [s, s], [s, s]])[0]
    far = [s, *range(1, inst.n), s]  # every node in one tour: far over the budget
    assert "flies" in bh.retimed_violations(inst, [far, [s, s], [s, s]])[0]


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> Path:
    need_module("pyvrp", "the baseline of the benchmark")
    out = tmp_path_factory.mktemp("heldout")
    proc = run_bench("bench_heldout.py", "--quick", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    for name in ("heldout.csv", "heldout-tours.json", "heldout.md"):
        assert f"wrote {out / name}" in proc.stdout
    return out


def test_the_quick_run_writes_every_plan_and_they_are_feasible(quick):
    rows = list(csv.DictReader((quick / "heldout.csv").open(encoding="utf-8")))
    tours = json.loads((quick / "heldout-tours.json").read_text(encoding="utf-8"))["instances"]
    assert [r["instance"] for r in rows] == bh.QUICK
    spec = {i[0]: i for i in bh.INSTANCES}
    for r in rows:
        _, layout, uavs, fraction, seed = spec[r["instance"]]
        inst = bh.make_instance(layout, uavs, fraction, seed)
        assert tours[r["instance"]]["digest"] == inst.digest
        for method, limit in bh.QUICK_RUNS:
            k = bh.key(method, limit)
            plan_tours = tours[r["instance"]]["plans"][k]
            assert independent_violations(inst, plan_tours) == []
            visited = {v for t in plan_tours for v in t} - {inst.source}
            assert float(r[k]) == len(visited) > 0, k
    text = (quick / "heldout.md").read_text(encoding="utf-8")
    assert text.startswith("# swarm on 600-node fields from held-out generators")
    assert "- swarm@1 >= pyvrp@1: " in text and "swarm@10 > pyvrp@30" not in text
