"""Benchmark of the ``swarm`` planner against GB/DP, PyVRP and OR-Tools (issue 5).

Paper-sized instances: the 600-node grid (``generators.grid(20, 30, 2000, 3000)``) and
600 random nodes (``generators.random(600, 2000, 3000)``), 4 and 5 UAVs, budgets
U[20, 30] min, ``--seeds`` seeds each. Targets: swarm at 1 s >= PyVRP at 10 s, swarm at
0.2 s > OR-Tools at 10 s (mean coverage). With ``--top`` it also runs swarm on TOP
benchmark files (mean gap to the reference scores, per set).

Writes ``swarm.md`` and ``swarm.csv`` (and ``swarm-top.csv``) into a new temporary folder
or ``--out DIR``; ``--write`` replaces the committed ones in ``benchmarks/results/``
(a full run only: not with ``--no-paper``)::

    python benchmarks/bench_swarm.py --quick
    python benchmarks/bench_swarm.py --seeds 10 --write
    python benchmarks/bench_swarm.py --no-paper --top --top-glob 'p[1-6].*.txt' --out top-run

``--top`` runs the files one after the other in this process; the full TOP table in
``benchmarks/results/top.md`` comes from the parallel experiment instead::

    swarmsearch experiment top --time-limit 3 --workers 2 -o OUTDIR
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from statistics import mean

from _results import add_options, output_dir, write_csv, write_text
from swarmsearch import generators
from swarmsearch.experiments.top import benchmark_dir, read_references, run_one, summarise
from swarmsearch.planners import plan
from swarmsearch.planners.swarm import warmup

SOLVERS = [
    ("gb", None),
    ("dp", None),
    ("swarm", 0.2),
    ("swarm", 1.0),
    ("pyvrp", 10.0),
    ("ortools", 10.0),
]


def paper_rows(seeds: int, solvers: list[tuple[str, float | None]]) -> list[dict]:
    rows = []
    for gen in ("grid", "random"):
        for k in (4, 5):
            for seed in range(seeds):
                if gen == "grid":
                    inst = generators.grid(20, 30, 2000, 3000, n_uavs=k, rng=seed)
                else:
                    inst = generators.random(600, 2000, 3000, n_uavs=k, rng=seed)
                for method, limit in solvers:
                    p = plan(inst, method, rng=seed, time_limit=limit)
                    rows.append(
                        {
                            "generator": gen,
                            "uavs": k,
                            "seed": seed,
                            "solver": method,
                            "limit_s": limit or "",
                            "coverage": p.coverage,
                            "time_s": p.runtime,
                            "feasible": p.is_feasible(),
                        }
                    )
                    print(rows[-1], flush=True)
    return rows


def paper_table(rows: list[dict]) -> str:
    keys = [(m, lim) for m, lim in SOLVERS if any(r["solver"] == m for r in rows)]
    head = " | ".join(f"{m}{f' {lim:g} s' if lim else ''}" for m, lim in keys)
    lines = [f"| setting | {head} |", "|---" * (len(keys) + 1) + "|"]
    for gen in ("grid", "random"):
        for k in (4, 5):
            cells = []
            for m, lim in keys:
                sel = [
                    r
                    for r in rows
                    if r["generator"] == gen
                    and r["uavs"] == k
                    and r["solver"] == m
                    and r["limit_s"] == (lim or "")
                ]
                ok = all(r["feasible"] for r in sel)
                flag = "" if ok else " INFEASIBLE"
                cells.append(
                    f"{100 * mean(r['coverage'] for r in sel):.2f} % "
                    f"({mean(r['time_s'] for r in sel):.2f} s){flag}"
                )
            lines.append(f"| {gen}, K={k} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def top_rows(pattern: str, limit: float, outdir: Path) -> list[dict]:
    folder = benchmark_dir(None)
    refs = read_references(folder)
    rows = []
    for path in sorted(folder.glob(pattern)):
        if path.name in refs:
            rows.append(
                run_one(
                    str(path),
                    refs[path.name],
                    algorithm="swarm",
                    time_limit=limit,
                    seed=0,
                    outdir=str(outdir),
                )
            )
            print(rows[-1], flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--quick", action="store_true", help="2 seeds")
    ap.add_argument("--no-paper", action="store_true", help="skip the 600-node instances")
    ap.add_argument("--top", action="store_true", help="also run the TOP benchmark")
    ap.add_argument("--top-glob", default="p[1-6].*.txt")
    ap.add_argument("--top-time", type=float, default=10.0)
    add_options(ap)
    args = ap.parse_args()
    out = output_dir(ap, args, skipped=["--no-paper"] if args.no_paper else [])
    began = time.perf_counter()
    warmup()
    parts = [
        f"# swarm benchmark\n\nnumba warm-up (compile or cache load): "
        f"{time.perf_counter() - began:.1f} s\n"
    ]
    if not args.no_paper:
        seeds = 2 if args.quick else args.seeds
        rows = paper_rows(seeds, SOLVERS)
        write_csv(out, "swarm.csv", rows)
        parts.append(
            f"\n## 600-node instances, {seeds} seeds each: mean coverage (mean time)\n\n"
            + paper_table(rows)
        )
    if args.top:
        above = out / "top-above"
        above.mkdir(exist_ok=True)
        rows = top_rows(args.top_glob, args.top_time, above)
        write_csv(out, "swarm-top.csv", rows)
        parts.append(
            f"\n## TOP benchmark ({args.top_glob}), swarm at {args.top_time:g} s\n\n"
            + summarise(rows)
        )
    print("".join(parts))
    write_text(out, "swarm.md", "".join(parts))


if __name__ == "__main__":
    main()
