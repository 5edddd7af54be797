"""The TSPLIB orienteering benchmark builds the published instances (no TSPLIB file shipped)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import bench_tsplib_op as op
from benchsupport import run_bench

TSP = """NAME : tiny5
COMMENT : five nodes
TYPE : TSP
DIMENSION : 5
EDGE_WEIGHT_TYPE : EUC_2D
NODE_COORD_SECTION
1 0.0 0.0
2 3.0 4.0
3 10.0 0.0
4 0.4 0.4
5 2.0e+01 0.0
EOF
"""


def _write(tmp_path: Path) -> Path:
    path = tmp_path / "tiny5.tsp"
    path.write_text(TSP, encoding="ascii")
    return path


def test_gen2_scores_are_the_published_ones() -> None:
    xy = np.zeros((5, 2))
    # OPLib's fl1400-gen2-50 starts 74, 15, 56 (1 + (7141 (i - 1) + 73) mod 100)
    assert op.op_scores(xy, 2)[:3].tolist() == [74.0, 15.0, 56.0]
    assert op.op_scores(xy, 1).tolist() == [1.0] * 5


def test_gen3_scores_use_tsplib_distances_and_the_depot_scores_0(tmp_path: Path) -> None:
    xy = op.read_tsplib(_write(tmp_path))
    assert xy.shape == (5, 2)
    # TSPLIB distances from node 1: 0, 5, 10, nint(0.566) = 1, 20
    assert op.tsplib_distance(xy, xy[0]).tolist() == [0.0, 5.0, 10.0, 1.0, 20.0]
    scores = op.op_scores(xy, 3)
    assert scores.tolist() == [0.0, 1 + 24, 1 + 49, 1 + 4, 100.0]


def test_the_budget_is_half_the_optimal_tour_rounded_up(tmp_path: Path) -> None:
    _write(tmp_path)
    op.TSP_OPTIMUM["tiny5"] = 41
    try:
        inst, limit = op.make_instance(tmp_path, "tiny5", 2)
    finally:
        del op.TSP_OPTIMUM["tiny5"]
    assert limit == 21 and inst.budgets == (21.0,) and inst.speed == 1.0
    assert inst.source == 0 and inst.scores[0] == 74.0


def test_a_missing_tsplib_folder_is_one_line_and_exit_2(tmp_path: Path) -> None:
    for folder in (tmp_path / "nowhere", tmp_path):
        done = run_bench("bench_tsplib_op.py", "--tsplib", str(folder), timeout=120)
        assert done.returncode == 2
        assert done.stderr.count("\n") == 1 and done.stderr.startswith("error: --tsplib")
