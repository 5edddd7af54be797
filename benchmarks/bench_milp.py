"""Benchmark of the exact models (issue 3): time to prove optimality on 12 nodes, 2 UAVs.

P1 (and P2, for comparison) on ``generators.random(12, 2000, 3000, n_uavs=2)`` with
the generator's budgets (full cover is feasible); P3 on the same network with the
budgets of ``swarmsearch experiment optimality`` (mean budget = 0.5 x the
nearest-neighbour tour), where full coverage is out of reach. Target: under 60 s each.

Writes ``benchmarks/results/milp.md``::

    python benchmarks/bench_milp.py
    python benchmarks/bench_milp.py --seeds 5 --nodes 12 --uavs 2
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from _results import add_options, output_dir, write_text
from swarmsearch import generators
from swarmsearch.experiments.optimality import scaled_instance
from swarmsearch.milp import solve

TIME_LIMIT = 60.0


def rows(nodes: int, uavs: int, seeds: int) -> list[dict]:
    out = []
    for seed in range(seeds):
        full = generators.random(nodes, 2000, 3000, n_uavs=uavs, rng=seed)
        tight = scaled_instance(nodes, uavs, np.random.default_rng(seed), 0.5)
        runs = (
            ("p1", "p1", full, {}),
            ("p1 (MTZ only)", "p1", full, {"strengthen": False}),
            ("p2", "p2", full, {}),
            ("p3", "p3", tight, {}),
        )
        for label, kind, inst, options in runs:
            began = time.perf_counter()
            result = solve(inst, kind, time_limit=TIME_LIMIT, **options)
            wall = time.perf_counter() - began
            out.append(
                {
                    "seed": seed,
                    "model": label,
                    "status": result.status,
                    "objective": result.objective,
                    "bound": result.bound,
                    "time": wall,
                    "solves": result.iterations,
                    "cuts": result.cuts,
                    "budgets": inst.budgets,
                }
            )
            print(f"seed {seed} {label}: {result.status} in {wall:.2f} s", file=sys.stderr)
    return out


def _num(value: float | None) -> str:
    """A table cell: no solution or no bound yet (None, inf) shows as a dash."""
    return f"{value:.2f}" if value is not None and np.isfinite(value) else "-"


def markdown(table: list[dict], nodes: int, uavs: int, command: str) -> str:
    lines = [
        "# Exact models benchmark",
        "",
        f"`{command}` — {nodes} nodes, {uavs} UAVs, HiGHS single-threaded, "
        f"time limit {TIME_LIMIT:g} s, mip_rel_gap 1e-6.",
        "P1/P2: generator budgets (objective = total flight time, s). "
        "P3: mean budget 0.5 x nearest-neighbour tour (objective = nodes visited).",
        "",
        "| seed | model | status | objective | bound | time (s) | MIP solves | cuts (9) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in table:
        lines.append(
            f"| {r['seed']} | {r['model']} | {r['status']} | {_num(r['objective'])} | "
            f"{_num(r['bound'])} | {r['time']:.2f} | {r['solves']} | {r['cuts']} |"
        )
    lines += ["", "| model | mean time (s) | worst time (s) | proven optimal |"]
    lines.append("|---|---|---|---|")
    for kind in ("p1", "p1 (MTZ only)", "p2", "p3"):
        mine = [r for r in table if r["model"] == kind]
        times = [r["time"] for r in mine]
        proven = sum(r["status"] == "optimal" for r in mine)
        lines.append(f"| {kind} | {np.mean(times):.2f} | {max(times):.2f} | {proven}/{len(mine)} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--nodes", type=int, default=12)
    parser.add_argument("--uavs", type=int, default=2)
    parser.add_argument("--seeds", type=int, default=5)
    add_options(parser)
    args = parser.parse_args()
    folder = output_dir(parser, args)
    table = rows(args.nodes, args.uavs, args.seeds)
    command = "python benchmarks/bench_milp.py " + " ".join(sys.argv[1:])
    text = markdown(table, args.nodes, args.uavs, command.strip())
    print(text)
    write_text(folder, "milp.md", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
