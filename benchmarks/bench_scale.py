"""Benchmark of ``swarm`` against PyVRP at 2,000, 5,000 and 10,000 nodes (issue 14, scale).

Target: at 2,000 / 5,000 / 10,000 nodes in the 55-75 % coverage regime, swarm@30 s >=
PyVRP@30 s on every instance.

Fields from ``bench_hard.py``'s generators (imported, the same square of 3 km: more nodes
are a denser field): uniform random and Gaussian clusters at every size, uniform with
holes and an S-shaped corridor at 2,000. The source is 100 m off the bottom-left corner,
the UAVs fly at 10 m/s (4 at 2,000 nodes, 6 at 5,000, 10 at 10,000), every node scores 1
(objective ``coverage`` for swarm, prize 1 for PyVRP). Budget rule: ``fraction`` times
the nearest-neighbour tour through every node from the source, shared by the UAVs
(each gets ``fraction * tour / UAVs``), the fraction chosen per layout so that the best
plan covers 55-75 % of the nodes (the achieved coverage is in the table, and checked).

For every instance, one after the other on the same field: PyVRP at 30 s, swarm at
30 s, swarm at 10 s. Each planner gets a fresh copy of the instance, so each pays for
its own cost matrix (swarm's time limit includes its set-up; PyVRP's bounds its search
only, its wall time is in the table). Every plan is checked with its own
:meth:`~swarmsearch.plan.Plan.violations` (an infeasible plan counts as 0). Recorded per
run: the score, the wall time of the call, and for swarm the iterations, the time of
its first best-so-far (set-up and seeds done) and ``info["set_up"]`` if it fell back to
GB's plan; per instance the 1-minute load average (the machine is shared) and the
process's peak memory so far.

Writes ``scale.md``, ``scale.csv`` and ``scale-tours.json`` (every plan's tours, to be
checked again) into a new temporary folder or ``--out DIR``; ``--write`` replaces the
committed ones (a full run only). ``--quick`` plans one 2,000-node field at 2 s::

    python benchmarks/bench_scale.py --quick --out /tmp/scale
    python benchmarks/bench_scale.py --write
"""

from __future__ import annotations

import json
import os
import resource
import time
from typing import Any

from _results import (
    add_limit_options,
    checked_limits,
    new_parser,
    output_dir,
    partial_flags,
    run_cells,
    run_heads,
    selected,
    write_csv,
    write_text,
)
from bench_hard import make_instance as hard_instance
from swarmsearch.atomic import write_text_atomic
from swarmsearch.instance import Instance
from swarmsearch.planners import plan
from swarmsearch.planners.swarm import warmup

#: (name, layout, nodes, UAVs, budget fraction of the nearest-neighbour tour, seed).
INSTANCES = [
    ("uniform-2000", "uniform", 2000, 4, 0.5, 21),
    ("gauss-2000", "gauss", 2000, 4, 0.45, 22),
    ("holes-2000", "holes", 2000, 4, 0.5, 23),
    ("corridor-S-2000", "corridor-S", 2000, 4, 0.62, 24),
    ("uniform-5000", "uniform", 5000, 6, 0.5, 25),
    ("gauss-5000", "gauss", 5000, 6, 0.5, 26),
    ("uniform-10000", "uniform", 10000, 10, 0.55, 27),
    ("gauss-10000", "gauss", 10000, 10, 0.55, 28),
]
QUICK = ["uniform-2000"]
#: swarm's time limits (run in this order, after PyVRP), and PyVRP's.
SWARM_LIMITS, PYVRP_LIMIT = (30.0, 10.0), 30.0
#: ``--quick``: every limit (when the limits are not given).
QUICK_LIMIT = 2.0
#: The coverage regime the target is about.
REGIME = (0.55, 0.75)


def make_instance(name: str) -> Instance:
    """The benchmark field ``name`` (one of :data:`INSTANCES`)."""
    spec = next(i for i in INSTANCES if i[0] == name)
    _, layout, nodes, uavs, fraction, seed = spec
    return hard_instance(layout, uavs, fraction, seed, nodes=nodes)


def key(method: str, limit: float) -> str:
    return f"{method}@{limit:g}"


def _peak_gib() -> float:
    """This process's peak resident memory so far (GiB; Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20


def run_one(inst: Instance, method: str, limit: float) -> tuple[dict[str, Any], list[list[int]]]:
    """One planner call on a fresh copy of ``inst`` (no cost matrix yet): its row cells."""
    fresh = inst.replace()  # a new object: its own, empty, cost-matrix cache
    options: dict[str, Any] = {"objective": "coverage"} if method == "swarm" else {}
    began = time.perf_counter()
    p = plan(fresh, method, rng=0, time_limit=limit, **options)
    wall = time.perf_counter() - began
    bad = p.violations()
    k = key(method, limit)
    if bad:
        print(f"{inst.name} {k}: infeasible plan, counted as 0: {bad[0]}", flush=True)
    cells: dict[str, Any] = {
        k: 0.0 if bad else p.score,
        k + "_s": round(wall, 2),
        k + "_checked": True,
        k + "_violations": len(bad),
    }
    if method == "swarm":
        info = p.info or {}
        trace = info.get("trace") or []
        cells[k + "_iterations"] = int(info.get("iterations", 0))
        cells[k + "_first_s"] = round(float(trace[0][0]), 2) if trace else ""
        cells[k + "_seed"] = str(info.get("seed", ""))
        cells[k + "_set_up"] = str(info.get("set_up", ""))
    return cells, [list(map(int, t)) for t in p.tours]


def run(names: list[str], limits: tuple[float, ...], pyvrp_limit: float) -> tuple[list, dict]:
    warmup()
    runs = [("pyvrp", pyvrp_limit), *(("swarm", t) for t in limits)]
    rows, tours = [], {}
    for name, layout, nodes, uavs, fraction, _seed in INSTANCES:
        if name not in names:
            continue
        inst = make_instance(name)
        row: dict[str, Any] = {
            "instance": name,
            "layout": layout,
            "nodes": nodes,
            "uavs": uavs,
            "fraction": fraction,
            "budget_s": round(inst.budgets[0], 1),
            "load_start": round(os.getloadavg()[0], 2),
        }
        plans = {}
        for method, limit in runs:
            cells, plans[key(method, limit)] = run_one(inst, method, limit)
            row.update(cells)
        best = max(row[key(*r)] for r in runs)
        row["coverage"] = round(best / (nodes - 1), 4)
        row["load"] = round(os.getloadavg()[0], 2)
        row["peak_gib"] = round(_peak_gib(), 2)
        rows.append(row)
        tours[name] = {"digest": inst.digest, "plans": plans}
        print({k: v for k, v in row.items() if not k.endswith(("_checked", "_seed"))}, flush=True)
    return rows, tours


def table(rows: list[dict], limits: tuple[float, ...], pyvrp_limit: float) -> str:
    ref = key("pyvrp", pyvrp_limit)
    main_key = key("swarm", max(limits))
    heads = [ref, *(key("swarm", t) for t in limits)]
    wins = [r[main_key] >= r[ref] for r in rows]
    regime = [REGIME[0] <= r["coverage"] <= REGIME[1] for r in rows]
    lines = [
        "# swarm at 2,000-10,000 nodes (issue 14)",
        "",
        "Nodes covered (unit scores; swarm's objective `coverage`), seed 0, every plan "
        "checked by its own `violations()` (infeasible = 0); on each instance the runs go "
        "one after the other in the column order, each on a fresh copy of the instance (each "
        "pays for its own cost matrix); budget = fraction of the nearest-neighbour tour, "
        "shared by the UAVs; coverage = the best run's share of the nodes; s = wall seconds "
        "of the call (PyVRP's limit bounds its search only); it = swarm's iterations; "
        "first = seconds to swarm's first best-so-far (set-up and seeds); load = 1-minute "
        "load average at the start / end of the instance (2 shared cores).",
        "",
        "| instance | nodes | UAVs | budget | coverage | "
        + run_heads(heads)
        + f" | {main_key} − {ref} | it@{max(limits):g} | first | set-up | load |",
        "|---" * (10 + len(heads)) + "|",
    ]
    for r in rows:
        fell = "GB (fell back)" if r[main_key + "_set_up"] else "search"
        lines.append(
            f"| {r['instance']} | {r['nodes']} | {r['uavs']} | {r['fraction']:.0%} | "
            f"{r['coverage']:.1%} | " + run_cells(r, heads) + f" | {r[main_key] - r[ref]:+.0f}"
            f" | {r[main_key + '_iterations']} | {r[main_key + '_first_s']} | {fell}"
            f" | {r['load_start']} / {r['load']} |"
        )
    lines += [
        "",
        f"- swarm@{max(limits):g} s >= PyVRP@{pyvrp_limit:g} s on every instance: "
        f"**{'yes' if all(wins) else 'no'}** ({sum(wins)} of {len(rows)})",
        f"- coverage in {REGIME[0]:.0%}-{REGIME[1]:.0%} on every instance: "
        f"**{'yes' if all(regime) else 'no'}** ({sum(regime)} of {len(rows)})",
        f"- plans checked: {sum(r[h + '_checked'] for r in rows for h in heads)}, "
        f"infeasible: {sum(r[h + '_violations'] > 0 for r in rows for h in heads)}",
        f"- peak memory of the process: {max(r['peak_gib'] for r in rows):.1f} GiB",
    ]
    falls = [(r["instance"], h, r[h + "_set_up"]) for r in rows for h in heads[1:]]
    for name, h, why in falls:
        if why:
            lines.append(f"- {name} {h} fell back to GB: {why}")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = new_parser(__doc__, f"only {', '.join(QUICK)}, at {QUICK_LIMIT:g} s")
    add_limit_options(parser, SWARM_LIMITS, PYVRP_LIMIT)
    args = parser.parse_args()
    limits = checked_limits(parser, args)
    names = selected(parser, args, [i[0] for i in INSTANCES], QUICK)
    skipped = partial_flags(args, SWARM_LIMITS, PYVRP_LIMIT)
    out = output_dir(parser, args, skipped)
    pyvrp_limit = args.pyvrp_limit
    if args.quick:
        if tuple(args.limits) == SWARM_LIMITS:
            limits = (QUICK_LIMIT,)
        if pyvrp_limit == PYVRP_LIMIT:
            pyvrp_limit = QUICK_LIMIT
    rows, tours = run(names, limits, pyvrp_limit)
    write_csv(out, "scale.csv", rows)
    path = out / "scale-tours.json"
    write_text_atomic(path, json.dumps({"instances": tours}, separators=(",", ":")) + "\n")
    print(f"wrote {path}")
    write_text(out, "scale.md", table(rows, limits, pyvrp_limit))


if __name__ == "__main__":
    main()
