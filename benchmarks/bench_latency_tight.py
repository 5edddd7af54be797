"""Tight budgets: what swarm's latency objective costs in score and saves in latency (issue 14).

Where the budgets are too tight to visit every reachable node, the latency objective
(swarm's default) stops its coverage search at ``COVERAGE_SHARE`` of the limit, searches
for less latency at that score for the rest, and flies every tour the way round that sees
its score sooner. This script measures that against the ``coverage`` objective (the same
search to the end, ties broken by total time) on the same instance, one after the other,
at each limit and seed: score (nodes, or the probability covered), and latency (the
score-weighted mean time to first sight over the visited nodes, from :class:`Plan`).

Instances: every other field of ``bench_hard.py`` (600 nodes, unit scores, 3-4 UAVs, tight
budgets) with other seeds than the committed table, and the two tight fields of
``bench_latency.py`` (300-400 nodes, one with a probability map) with their own and other
seeds. Every plan is checked with :meth:`Plan.violations` (an infeasible one stops the run).

Writes ``latency-tight.md`` and ``latency-tight.csv`` into a new temporary folder, ``--out
DIR``, or with ``--write`` the committed ones::

    python benchmarks/bench_latency_tight.py --quick --out /tmp/lt
    python benchmarks/bench_latency_tight.py --write
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time

from _results import add_options, output_dir, write_csv, write_text
from bench_hard import INSTANCES as HARD
from bench_hard import make_instance as hard_instance
from bench_latency import INSTANCES as LATENCY
from bench_latency import make_instance as latency_instance
from swarmsearch.instance import Instance
from swarmsearch.planners import plan
from swarmsearch.planners.swarm import COVERAGE_SHARE, warmup

#: Time limits (s) and planner seeds of a full run.
LIMITS, SEEDS = (1.0, 5.0), (0, 1)
#: A quick run: one small instance, one limit, one seed.
QUICK_LIMIT = 0.5
OBJECTIVES = ("coverage", "latency")


def instances(quick: bool) -> list[tuple[str, Instance]]:
    """The fields: (name, instance)."""
    tight = [s for s in LATENCY if s.budget == "tight"]
    if quick:
        return [(tight[-1].name, latency_instance(tight[-1]))]
    out = [(f"{name}-s{seed + 100}", hard_instance(layout, uavs, fraction, seed + 100))
           for name, layout, uavs, fraction, seed in HARD[::2]]  # fmt: skip
    for spec in tight:
        out.append((spec.name, latency_instance(spec)))
        other = dataclasses.replace(spec, seed=spec.seed + 90)
        out.append((f"{spec.name}-s{other.seed}", latency_instance(other)))
    return out


def run(fields: list[tuple[str, Instance]], limits: tuple[float, ...], seeds: tuple[int, ...]):
    warmup()
    rows = []
    for name, inst in fields:
        for limit in limits:
            for seed in seeds:
                row: dict = {"instance": name, "nodes": inst.n, "uavs": inst.n_uavs}
                row.update(limit=limit, seed=seed)
                for objective in OBJECTIVES:
                    p = plan(inst, "swarm", rng=seed, time_limit=limit, objective=objective)
                    bad = p.violations()
                    if bad:
                        raise SystemExit(f"{name} {objective}@{limit:g}: infeasible: {bad[0]}")
                    row[f"{objective}_score"] = round(p.score, 6)
                    row[f"{objective}_latency_min"] = round(p.latency / 60, 4)
                    row[f"{objective}_s"] = round(p.runtime or 0.0, 2)
                row["reversed"] = p.info.get("reversed", 0)
                row["latency_phase"] = p.info.get("latency_phase")
                row["load"] = round(os.getloadavg()[0], 2)
                rows.append(row)
                print(row, flush=True)
    return rows


def table(rows: list[dict], wall: float) -> str:
    lines = [
        "# Tight budgets: the latency objective against coverage (issue 14)",
        "",
        f"swarm's `latency` objective (coverage search to {COVERAGE_SHARE:.0%} of the limit, "
        "then a latency search at its score, then each tour flown the way round that sees "
        "its score sooner) against `coverage` (the same search to the end), one after the "
        "other on each instance, limit and seed. score = nodes (unit scores) or the "
        "probability covered; latency = score-weighted mean minutes to first sight over the "
        "visited nodes. Δ = latency minus coverage. load = 1-minute load average after "
        "the pair (2 shared cores).",
        "",
        "| instance | limit s | seed | score: coverage | score: latency | Δ score | "
        "latency min: coverage | latency min: latency | Δ latency | tours turned | load |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ds = r["latency_score"] - r["coverage_score"]
        dl = r["latency_latency_min"] / r["coverage_latency_min"] - 1
        lines.append(
            f"| {r['instance']} | {r['limit']:g} | {r['seed']} | {r['coverage_score']:g} | "
            f"{r['latency_score']:g} | {ds:+.4g} | {r['coverage_latency_min']:.3f} | "
            f"{r['latency_latency_min']:.3f} | {dl:+.1%} | {r['reversed']} | {r['load']} |"
        )
    lines += ["", "Sums per limit (score summed as given; the latencies summed in minutes):", ""]
    lines += ["| limit s | runs | score: coverage | score: latency | latency: coverage | "
              "latency: latency |", "|---|---|---|---|---|---|"]  # fmt: skip
    for limit in sorted({r["limit"] for r in rows}):
        sub = [r for r in rows if r["limit"] == limit]
        cs, ls = (sum(r[f"{o}_score"] for r in sub) for o in OBJECTIVES)
        cl, ll = (sum(r[f"{o}_latency_min"] for r in sub) for o in OBJECTIVES)
        lines.append(
            f"| {limit:g} | {len(sub)} | {cs:.2f} | {ls:.2f} ({ls / cs - 1:+.2%}) | "
            f"{cl:.2f} | {ll:.2f} ({ll / cl - 1:+.2%}) |"
        )
    lines += ["", f"The run took {wall:.0f} s of wall time.", ""]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"one field at {QUICK_LIMIT:g} s")
    add_options(parser)
    args = parser.parse_args()
    out = output_dir(parser, args, ["--quick"] if args.quick else [])
    limits, seeds = ((QUICK_LIMIT,), (0,)) if args.quick else (LIMITS, SEEDS)
    began = time.perf_counter()
    rows = run(instances(args.quick), limits, seeds)
    if not all(math.isfinite(r["latency_latency_min"]) for r in rows):
        raise SystemExit("a plan visited nothing: no latency to compare")
    write_csv(out, "latency-tight.csv", rows)
    write_text(out, "latency-tight.md", table(rows, time.perf_counter() - began))


if __name__ == "__main__":
    main()
