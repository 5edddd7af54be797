"""Speed of the paper's four heuristics (issue 2 targets), results to benchmarks/results/.

    python benchmarks/bench_core.py [--seeds 10] [--skip-scale]

Per heuristic and network (600-node grid and random, 4/5/6 UAVs, B ~ U[20, 30] min):
median in-process time per plan after one warm-up plan. Then GB and DP on 100,000
random nodes with 20 UAVs, each in a fresh process, with wall time and peak RSS.
The machine is shared and noisy, so every time is also given as a ratio to a fixed
NumPy workload (a 600 x 600 cost matrix, 200 times) measured in the same run.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import time

import numpy as np

import swarmsearch
from _results import add_options, output_dir, write_text
from swarmsearch import generators

TARGETS_MS = {"gb": 5.0, "dp": 5.0, "cv-ax": 100.0, "cv-opt": 2000.0}

SCALE_CHILD = """
import resource, sys, time
import swarmsearch
from swarmsearch import generators
inst = generators.random(100_000, 2000.0, 3000.0, n_uavs=20, rng=1)
t = time.perf_counter()
plan = swarmsearch.plan(inst, sys.argv[1])
wall = time.perf_counter() - t
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
print(wall, peak, plan.coverage, plan.is_feasible())
"""


def baseline_seconds() -> float:
    pts = np.random.default_rng(0).uniform(0, 3000, (600, 2))
    t = time.perf_counter()
    for _ in range(200):
        d = pts[:, None, :] - pts[None, :, :]
        np.hypot(d[..., 0], d[..., 1])
    return (time.perf_counter() - t) / 200


def time_heuristics(seeds: int) -> list[dict]:
    rows = []
    for network, maker in (("grid", generators.grid), ("random", generators.random)):
        for uavs in (4, 5, 6):
            instances = [maker(n_uavs=uavs, rng=seed) for seed in range(seeds)]
            for method in TARGETS_MS:
                swarmsearch.plan(instances[0], method)  # warm-up
                times, coverage = [], []
                for inst in instances:
                    inst.cost_matrix()  # the matrix is part of the instance, built once
                    t = time.perf_counter()
                    plan = swarmsearch.plan(inst, method)
                    times.append(time.perf_counter() - t)
                    coverage.append(plan.coverage)
                    assert plan.is_feasible()
                rows.append(
                    {
                        "network": network,
                        "uavs": uavs,
                        "algorithm": method,
                        "median_ms": 1000 * statistics.median(times),
                        "max_ms": 1000 * max(times),
                        "mean_coverage": statistics.fmean(coverage),
                    }
                )
                print(rows[-1], flush=True)
    return rows


def time_scale() -> list[dict]:
    rows = []
    for method in ("gb", "dp"):
        out = subprocess.run(
            [sys.executable, "-c", SCALE_CHILD, method], capture_output=True, text=True, check=True
        ).stdout.split()
        wall, peak, coverage, feasible = float(out[0]), float(out[1]), float(out[2]), out[3]
        rows.append(
            {
                "algorithm": method,
                "seconds": wall,
                "peak_gib": peak,
                "coverage": coverage,
                "feasible": feasible == "True",
            }
        )
        print(rows[-1], flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--skip-scale", action="store_true")
    add_options(parser)
    args = parser.parse_args()
    out = output_dir(parser, args, skipped=["--skip-scale"] if args.skip_scale else [])
    base = baseline_seconds()
    rows = time_heuristics(args.seeds)
    scale = [] if args.skip_scale else time_scale()
    base_after = baseline_seconds()
    record = {
        "command": "python benchmarks/bench_core.py " + " ".join(sys.argv[1:]),
        "machine": f"{platform.machine()}, {platform.python_version()}",
        "baseline_ms": [1000 * base, 1000 * base_after],
        "heuristics": rows,
        "scale": scale,
    }
    write_text(out, "core.json", json.dumps(record, indent=2) + "\n")
    lines = [
        "# Core heuristics: speed",
        "",
        f"Command: `{record['command']}` ({record['machine']}).",
        f"Baseline (600x600 NumPy cost matrix): {1000 * base:.2f} ms before, "
        f"{1000 * base_after:.2f} ms after the run.",
        "",
        "| network | UAVs | algorithm | median ms | max ms | x baseline | target ms "
        "| mean coverage |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['network']} | {r['uavs']} | {r['algorithm']} | {r['median_ms']:.2f} | "
            f"{r['max_ms']:.2f} | {r['median_ms'] / (1000 * base):.1f} | "
            f"{TARGETS_MS[r['algorithm']]:g} | {r['mean_coverage']:.3f} |"
        )
    if scale:
        lines += [
            "",
            "100,000 random nodes, 20 UAVs (fresh process each; target < 5 s, < 2 GiB):",
            "",
            "| algorithm | seconds | peak RSS GiB | coverage | feasible |",
            "|---|---|---|---|---|",
        ]
        for r in scale:
            lines.append(
                f"| {r['algorithm']} | {r['seconds']:.2f} | {r['peak_gib']:.2f} | "
                f"{r['coverage']:.3f} | {r['feasible']} |"
            )
    print("\n".join(lines))
    write_text(out, "core.md", "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
