"""The parallel-chains benchmark: its quick run and its refusals."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

import bench_workers as bw
from benchsupport import committed_results, run_bench


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("workers")
    proc = run_bench("bench_workers.py", "--quick", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    for name in ("workers.csv", "workers.md"):
        assert f"wrote {out / name}" in proc.stdout
    return out


def test_the_quick_run_has_every_call_and_counts_the_chains(quick: Path) -> None:
    rows = list(csv.DictReader((quick / "workers.csv").open(encoding="utf-8")))
    _, seeds, iterations = bw.QUICK_RUN
    timed = [r for r in rows if r["part"] == "timed"]
    assert [(r["instance"], r["variant"]) for r in timed] == [
        (name, v) for name in bw.QUICK for _ in range(seeds) for v in ("w1", "w2")
    ]
    fixed = {(r["instance"], r["variant"]): r for r in rows if r["part"] == "fixed"}
    for name in bw.QUICK:
        # iterations per chain: w1 and w2-half the same total, the others twice it
        assert int(fixed[name, "w1"]["iterations"]) == iterations
        assert int(fixed[name, "w2-half"]["iterations"]) == iterations
        for label in ("w1-double", "w2", "w2-best-only"):
            assert int(fixed[name, label]["iterations"]) == 2 * iterations
    for r in rows:
        assert 0 < float(r["score"]) <= 599 and float(r["wall"]) > 0 and float(r["load"]) >= 0
    text = (quick / "workers.md").read_text(encoding="utf-8")
    assert text.startswith("# swarm's parallel search chains")
    assert "| total |" in text and "Total nodes: w1" in text


def test_write_refuses_a_partial_run() -> None:
    before = committed_results("workers.md", "workers.csv")
    proc = run_bench("bench_workers.py", "--quick", "--write")
    assert proc.returncode == 2 and "--quick" in proc.stderr
    assert committed_results("workers.md", "workers.csv") == before
    proc = run_bench("bench_workers.py", "--seeds", "0", "--out", "/nonexistent/x")
    assert proc.returncode == 2 and "--seeds" in proc.stderr
