"""Benchmark of ``swarm``'s parallel search chains (the ``workers`` option, issue 14).

On the 12 hard 600-node fields of ``bench_hard.py`` (objective ``coverage``, unit scores;
the held-out fields of ``bench_heldout.py`` are not used: they are for checking, not
tuning):

1. **timed**: swarm @ ``--limit`` (1 s) with ``workers=1`` and ``workers=2``, seeds 0 ..
   ``--seeds`` - 1, interleaved (w1, w2, w1, w2 ... on each instance and seed, so a change
   of the machine's load hits both): nodes covered, iterations (all chains), wall and CPU
   seconds of the call (CPU / wall near 2 means both chains had a core);
2. **fixed**: ``--iterations`` (200) per chain, seed 0: ``workers=1`` (200 in all) and
   twice as many (what twice the iterations would give one chain), ``workers=2`` with
   half as many each (the same total as ``workers=1``), ``workers=2`` (twice the work: what
   two cores buy), and ``workers=2`` without ``ADOPT`` (at a sync a chain behind only takes
   the global best as its best, and restarts from it at its next ``RESTART``).
   Deterministic: the load changes only the seconds.

Every plan is checked by its own :meth:`~swarmsearch.plan.Plan.violations` (an infeasible
plan stops the run). The 1-minute load average is recorded in every row (the machine is
shared; run it with ``nice``). Writes ``workers.md`` and ``workers.csv`` into a new
temporary folder or ``--out DIR``; ``--write`` replaces the committed ones (a full run
only)::

    nice -n 10 python benchmarks/bench_workers.py --quick --out /tmp/workers
    nice -n 10 python benchmarks/bench_workers.py --write
"""

from __future__ import annotations

import os
import time
from statistics import mean

from _results import (
    new_parser,
    output_dir,
    selected,
    selection_flags,
    write_csv,
    write_text,
)
from bench_hard import INSTANCES, make_instance
from swarmsearch.planners import plan
from swarmsearch.planners import swarm as sw

QUICK = ["uniform-3a", "corridor-S-4"]
#: Defaults of a full run: time limit (s), seeds of the timed part, iterations per chain.
LIMIT, SEEDS, ITERATIONS = 1.0, 3, 200
#: The quick run's (seconds, seeds, iterations).
QUICK_RUN = (0.3, 1, 16)
#: The fixed-iteration variants: (label, workers, share of the iterations, ADOPT).
FIXED = [
    ("w1", 1, 1.0, True),
    ("w1-double", 1, 2.0, True),
    ("w2-half", 2, 0.5, True),
    ("w2", 2, 1.0, True),
    ("w2-best-only", 2, 1.0, False),
]


def one(inst, *, seed: int, workers: int, limit: float | None, iterations: int | None) -> dict:
    """One call: its score, iterations, wall and CPU seconds, and the load after it."""
    options = {"time_limit": limit} if iterations is None else {"iterations": iterations}
    began, cpu = time.perf_counter(), time.process_time()
    p = plan(inst, "swarm", rng=seed, objective="coverage", workers=workers, **options)
    wall, cpu = time.perf_counter() - began, time.process_time() - cpu
    bad = p.violations()
    if bad:
        raise SystemExit(f"{inst.name} seed {seed} workers {workers}: infeasible plan: {bad[0]}")
    return {
        "score": p.score,
        "iterations": p.info["iterations"],
        "wall": round(wall, 3),
        "cpu": round(cpu, 3),
        "load": round(os.getloadavg()[0], 2),
    }


def run(names: list[str], limit: float, seeds: int, iterations: int) -> list[dict]:
    sw.warmup()
    rows: list[dict] = []
    fields = [(name, make_instance(layout, k, f, s)) for name, layout, k, f, s in INSTANCES]
    fields = [(name, inst) for name, inst in fields if name in names]
    for name, inst in fields:
        for seed in range(seeds):
            for workers in (1, 2):
                row = {"part": "timed", "instance": name, "seed": seed, "variant": f"w{workers}"}
                row.update(one(inst, seed=seed, workers=workers, limit=limit, iterations=None))
                rows.append(row)
                print(row, flush=True)
    for name, inst in fields:
        for label, workers, share, adopt in FIXED:
            default, sw.ADOPT = sw.ADOPT, adopt
            try:
                count = max(1, round(share * iterations))
                row = {"part": "fixed", "instance": name, "seed": 0, "variant": label}
                row.update(one(inst, seed=0, workers=workers, limit=None, iterations=count))
            finally:
                sw.ADOPT = default
            rows.append(row)
            print(row, flush=True)
    return rows


def table(rows: list[dict], limit: float, iterations: int) -> str:
    timed = [r for r in rows if r["part"] == "timed"]
    fixed = [r for r in rows if r["part"] == "fixed"]
    names = list(dict.fromkeys(r["instance"] for r in rows))
    loads = [r["load"] for r in rows]
    lines = [
        "# swarm's parallel search chains (`workers`, issue 14)",
        "",
        f"Hard 600-node fields of `bench_hard.py`, objective `coverage`; nodes covered (of "
        f"599), every plan checked by its own `violations()`. Load (1-minute average, 2 "
        f"shared cores) {min(loads):.1f}-{max(loads):.1f} over the run.",
        "",
        f"## @{limit:g} s, workers 1 vs 2 (interleaved; mean over seeds)",
        "",
        "| instance | nodes w1 | nodes w2 | w2 − w1 | iterations w1 | iterations w2 "
        "| CPU/wall w1 | CPU/wall w2 |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name in names:
        part = {v: [r for r in timed if r["instance"] == name and r["variant"] == v]
                for v in ("w1", "w2")}  # fmt: skip
        if not part["w1"]:
            continue
        s1, s2 = (mean(r["score"] for r in part[v]) for v in ("w1", "w2"))
        i1, i2 = (mean(r["iterations"] for r in part[v]) for v in ("w1", "w2"))
        u1, u2 = (mean(r["cpu"] / r["wall"] for r in part[v]) for v in ("w1", "w2"))
        lines.append(
            f"| {name} | {s1:.1f} | {s2:.1f} | {s2 - s1:+.1f} | {i1:.0f} | {i2:.0f} "
            f"| {u1:.2f} | {u2:.2f} |"
        )
    if timed:
        tot = {v: sum(r["score"] for r in timed if r["variant"] == v) for v in ("w1", "w2")}
        wins = sum(a["score"] < b["score"] for a, b in zip(timed[::2], timed[1::2], strict=True))
        losses = sum(a["score"] > b["score"] for a, b in zip(timed[::2], timed[1::2], strict=True))
        lines += [
            "",
            f"Total nodes: w1 {tot['w1']:.0f}, w2 {tot['w2']:.0f} ({tot['w2'] - tot['w1']:+.0f}); "
            f"w2 ahead in {wins}, behind in {losses} of {len(timed) // 2} (instance, seed) pairs.",
        ]
    if fixed:
        labels = [f[0] for f in FIXED]
        lines += [
            "",
            f"## Fixed iterations, seed 0 ({iterations} per chain; w1-double: "
            f"{2 * iterations}; w2-half: {iterations // 2} per chain, the same total as w1; "
            "w2-best-only: without ADOPT, a chain behind only takes the global best as its "
            "best)",
            "",
            "| instance | " + " | ".join(labels) + " |",
            "|---|" + "---:|" * len(labels),
        ]
        for name in names:
            cells = []
            for label in labels:
                r = next(r for r in fixed if r["instance"] == name and r["variant"] == label)
                cells.append(f"{r['score']:.0f} ({r['wall']:.1f} s)")
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        totals = " | ".join(
            f"{sum(r['score'] for r in fixed if r['variant'] == label):.0f}" for label in labels
        )
        lines.append(f"| total | {totals} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = new_parser(__doc__, f"only {', '.join(QUICK)}, @0.3 s, 1 seed, 16 iterations")
    parser.add_argument("--limit", type=float, default=LIMIT, help="seconds per timed call")
    parser.add_argument("--seeds", type=int, default=SEEDS, help="seeds of the timed part")
    parser.add_argument("--iterations", type=int, default=ITERATIONS, help="per chain (fixed)")
    args = parser.parse_args()
    if not (0 < args.limit <= 60 and 1 <= args.seeds <= 10 and 2 <= args.iterations <= 10**5):
        parser.error("--limit in (0, 60] s, --seeds 1-10, --iterations 2-100000")
    names = selected(parser, args, [i[0] for i in INSTANCES], QUICK)
    custom = (args.limit, args.seeds, args.iterations) != (LIMIT, SEEDS, ITERATIONS)
    out = output_dir(parser, args, selection_flags(args) + (["--limit etc."] if custom else []))
    limit, seeds, iterations = (
        QUICK_RUN if args.quick else (args.limit, args.seeds, args.iterations)
    )
    rows = run(names, limit, seeds, iterations)
    write_csv(out, "workers.csv", rows)
    write_text(out, "workers.md", table(rows, limit, iterations))


if __name__ == "__main__":
    main()
