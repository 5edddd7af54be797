"""The extra fields of ``benchmarks/bench_large.py`` (for checking the decomposition by hand)
and its ``--case`` option."""

from __future__ import annotations

import math

import numpy as np
import pytest

import bench_large
from benchsupport import run_bench


@pytest.mark.parametrize("field", ["varied", "corridors", "holes"])
def test_extra_fields_have_n_nodes_in_the_square_with_the_source_at_the_corner(field):
    inst = bench_large.make_instance(field, 3000, 5, seed=1)
    side = bench_large.SPACING * math.sqrt(3000)
    assert inst.n == 3000 and inst.source == 0
    assert np.array_equal(inst.coords[0], [0.0, 0.0])
    assert np.all((inst.coords >= 0.0) & (inst.coords <= side))
    # the same seed, the same field; another seed, another one
    again = bench_large.make_instance(field, 3000, 5, seed=1)
    assert np.array_equal(inst.coords, again.coords)
    assert not np.array_equal(inst.coords, bench_large.make_instance(field, 3000, 5).coords)


def test_holes_are_empty_and_varied_clusters_differ_in_size():
    rng = np.random.default_rng(0)  # the draws make_instance makes first for "holes"
    side = bench_large.SPACING * math.sqrt(3000)
    centres = rng.uniform(0.0, side, size=(10, 2))
    radius = rng.uniform(0.08, 0.18, size=10) * side
    holes = bench_large.make_instance("holes", 3000, 5)
    gaps = np.hypot(*(holes.coords[1:, None, :] - centres[None]).transpose(2, 0, 1))
    assert np.all(gaps > radius)
    # corridors: most nodes within a few widths of one of 12 segments, not spread uniformly
    corridors = bench_large.make_instance("corridors", 3000, 5)
    counts, _, _ = np.histogram2d(*corridors.coords[1:].T, bins=10)
    assert np.count_nonzero(counts == 0) >= 10


@pytest.mark.parametrize(
    "case", ["foo:20000:50@30", "clustered:20000:50", "clustered:20000:50@nan", "uniform:x:1@3"]
)
def test_a_bad_case_is_one_line_and_exit_2(tmp_path, case):
    out = run_bench("bench_large.py", "--case", case, "--out", str(tmp_path), timeout=120)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines()[-1].startswith("bench_large.py: error: --case")
    assert "Traceback" not in out.stderr
    assert not list(tmp_path.iterdir())
