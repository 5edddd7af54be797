"""swarm against PyVRP on 600-node fields from generators the search was never tuned on.

Issue 14's 600-node targets (swarm@1 s >= PyVRP@10 s on every instance, swarm@10 s >
PyVRP@30 s on average) will be checked on instances the project does not have.
``bench_hard.py``'s fields are the ones the search was developed on; this script's eight
generators are others, written after that work and used for no tuning: a ring (annulus),
a road network (nodes along random straight roads), a town (70 % of the nodes in one
dense patch, the rest sparse), a 6:1 strip, a uniform field with the source at its
centre (UAVs fly out in every direction), clusters of Zipf-distributed sizes, a coast (a
band along a random walk) and a grid with rectangular blocks taken out. Seeds 201 and up.

As in ``bench_hard.py``: 600 nodes (the source included), 10 m/s, unit scores (objective
``coverage`` for swarm, prize 1 for PyVRP), 3 or 4 UAVs sharing a fraction of the
nearest-neighbour tour through every node; on each instance, one after the other,
PyVRP@10 s, swarm@1 s, swarm@10 s, PyVRP@30 s, every plan checked by its own
``violations()`` and by an independent re-timing of its tours (an infeasible plan counts
as 0). The load average is recorded per instance.

Writes ``heldout.md``, ``heldout.csv`` and ``heldout-tours.json`` (every plan's tours and
its instance's digest, to be re-checked) into a new temporary folder or ``--out DIR``;
``--write`` replaces the committed ones (a full run only)::

    nice -n 10 python benchmarks/bench_heldout.py --out /tmp/heldout
    python benchmarks/bench_heldout.py --quick --out /tmp/q   # 2 fields, 1 s runs only
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from statistics import mean

import numpy as np

from _results import new_parser, run_cells, run_heads, selected_run, write_csv, write_text
from bench_clustered import nn_tour_length
from swarmsearch.atomic import write_text_atomic
from swarmsearch.instance import Instance
from swarmsearch.planners import plan
from swarmsearch.planners.swarm import warmup

#: Airspeed of the UAVs (m/s), nodes per field (the source included), square side (m).
SPEED, NODES, SIDE = 10.0, 600, 3000.0
#: (name, layout, UAVs, budget fraction of the nearest-neighbour tour, seed).
INSTANCES = [
    ("ring-3", "ring", 3, 0.55, 201),
    ("roads-4", "roads", 4, 0.8, 202),
    ("town-3", "town", 3, 0.5, 203),
    ("strip-4", "strip", 4, 0.7, 204),
    ("centre-3", "centre", 3, 0.6, 205),
    ("zipf-4", "zipf", 4, 0.9, 206),
    ("coast-3", "coast", 3, 0.75, 207),
    ("blocks-4", "blocks", 4, 0.65, 208),
]
QUICK = ["ring-3", "centre-3"]
#: (planner, time limit) in the order they run on each instance; --quick runs the first two.
RUNS = [("pyvrp", 10.0), ("swarm", 1.0), ("swarm", 10.0), ("pyvrp", 30.0)]
QUICK_RUNS = [("pyvrp", 1.0), ("swarm", 1.0)]


def ring(n: int, rng: np.random.Generator) -> np.ndarray:
    """An annulus of radii 0.3 and 0.5 side around the square's centre."""
    r = np.sqrt(rng.uniform((0.3 * SIDE) ** 2, (0.5 * SIDE) ** 2, n))
    a = rng.uniform(0, 2 * np.pi, n)
    return SIDE / 2 + np.column_stack([r * np.cos(a), r * np.sin(a)])


def roads(n: int, rng: np.random.Generator) -> np.ndarray:
    """Along 5-8 straight roads between random points of the square's edges, +-20 m."""
    k = int(rng.integers(5, 9))
    ends = rng.uniform(0, SIDE, (k, 2, 2))
    road = rng.integers(0, k, n)
    t = rng.uniform(0, 1, n)[:, None]
    a, b = ends[road, 0], ends[road, 1]
    return a + t * (b - a) + rng.normal(0, 20, (n, 2))


def town(n: int, rng: np.random.Generator) -> np.ndarray:
    """70 % in a dense 600 m patch, the rest uniform over the square."""
    dense = int(0.7 * n)
    corner = rng.uniform(0.2 * SIDE, 0.8 * SIDE - 600, 2)
    return np.vstack(
        [corner + rng.uniform(0, 600, (dense, 2)), rng.uniform(0, SIDE, (n - dense, 2))]
    )


def strip(n: int, rng: np.random.Generator) -> np.ndarray:
    """Uniform in a 7,200 m x 1,200 m strip (the same area as the square)."""
    return rng.uniform(0, 1, (n, 2)) * np.array([2.4 * SIDE, 0.4 * SIDE])


def zipf(n: int, rng: np.random.Generator) -> np.ndarray:
    """20 tight clusters (30-100 m) whose sizes follow 1/rank."""
    k = 20
    weights = 1.0 / np.arange(1, k + 1)
    counts = rng.multinomial(n, weights / weights.sum())
    centres = rng.uniform(0, SIDE, (k, 2))
    spread = rng.uniform(30, 100, k)
    return np.vstack([rng.normal(centres[c], spread[c], (counts[c], 2)) for c in range(k)])


def coast(n: int, rng: np.random.Generator) -> np.ndarray:
    """A 200 m band along a random walk of 60 steps across the square."""
    steps = rng.normal([SIDE / 60, 0], [15, 80], (60, 2))
    walk = np.vstack([[0.0, SIDE / 2], np.cumsum(steps, axis=0) + [0.0, SIDE / 2]])
    seg = rng.integers(0, 60, n)
    t = rng.uniform(0, 1, n)[:, None]
    return walk[seg] + t * (walk[seg + 1] - walk[seg]) + rng.uniform(-100, 100, (n, 2))


def blocks(n: int, rng: np.random.Generator) -> np.ndarray:
    """A regular grid over the square with 4 rectangular blocks (lakes, fields) left out."""
    side = np.linspace(0, SIDE, 40)
    pts = np.array(np.meshgrid(side, side)).reshape(2, -1).T
    keep = np.ones(len(pts), dtype=bool)
    for _ in range(4):
        lo = rng.uniform(0, 0.7 * SIDE, 2)
        hi = lo + rng.uniform(0.15 * SIDE, 0.3 * SIDE, 2)
        keep &= ~((pts >= lo) & (pts <= hi)).all(axis=1)
    pts = pts[keep]
    return pts[np.sort(rng.choice(len(pts), size=n, replace=False))]


LAYOUTS: dict[str, Callable[[int, np.random.Generator], np.ndarray]] = {
    "ring": ring,
    "roads": roads,
    "town": town,
    "strip": strip,
    "centre": lambda n, rng: rng.uniform(0, SIDE, (n, 2)),
    "zipf": zipf,
    "coast": coast,
    "blocks": blocks,
}


def make_instance(layout: str, uavs: int, fraction: float, seed: int) -> Instance:
    """One field: the source off the bottom-left corner (at the centre for ``centre``)."""
    rng = np.random.default_rng(seed)
    field = LAYOUTS[layout](NODES - 1, rng)
    source = [SIDE / 2, SIDE / 2] if layout == "centre" else field.min(axis=0) - 100.0
    xy = np.vstack([source, field])
    scores = np.ones(NODES)
    scores[0] = 0.0
    budgets = [fraction * nn_tour_length(xy, 0) / SPEED / uavs] * uavs
    return Instance(xy, source=0, speed=SPEED, budgets=budgets, scores=scores, name=layout)


def retimed_violations(inst: Instance, tours: list[list[int]]) -> list[str]:
    """Straight legs at the airspeed (still air, no overheads in these fields), re-timed
    here without the instance's flight model or the plan's figures."""
    bad = []
    for k, tour in enumerate(tours):
        if tour[0] != inst.source or tour[-1] != inst.source:
            bad.append(f"UAV {k + 1}: does not start and end at the source")
        legs = np.diff(inst.coords[np.asarray(tour, dtype=int)], axis=0)
        flown = float(np.hypot(*legs.T).sum()) / SPEED
        if flown > inst.budgets[k] * (1 + 1e-9):
            bad.append(f"UAV {k + 1}: flies {flown:.3f} s > {inst.budgets[k]:.3f} s")
    inner = [v for t in tours for v in t[1:-1]]
    if len(inner) != len(set(inner)):
        bad.append("a node is visited twice")
    return bad


def key(method: str, limit: float) -> str:
    return f"{method}@{limit:g}"


def run(names: list[str], runs: list[tuple[str, float]]) -> tuple[list[dict], dict]:
    """The rows of the table, and per instance its digest and every plan's tours."""
    warmup()
    rows, tours = [], {}
    for name, layout, uavs, fraction, seed in INSTANCES:
        if name not in names:
            continue
        inst = make_instance(layout, uavs, fraction, seed)
        row: dict = {"instance": name, "uavs": uavs, "fraction": fraction}
        tours[name] = {"digest": inst.digest, "plans": {}}
        for method, limit in runs:
            options = {"objective": "coverage"} if method == "swarm" else {}
            p = plan(inst, method, rng=0, time_limit=limit, **options)
            bad = p.violations() + retimed_violations(inst, p.tours)
            if bad:
                print(f"{name} {key(method, limit)}: infeasible plan, counted as 0: {bad[0]}")
            row[key(method, limit)] = 0.0 if bad else p.score
            tours[name]["plans"][key(method, limit)] = [[int(v) for v in t] for t in p.tours]
            row[key(method, limit) + "_s"] = round(p.runtime, 2)
        row["coverage"] = round(max(row[key(*r)] for r in runs) / (NODES - 1), 3)
        row["load"] = round(os.getloadavg()[0], 2)
        rows.append(row)
        print(row, flush=True)
    return rows, tours


def table(rows: list[dict], runs: list[tuple[str, float]]) -> str:
    heads = [key(*r) for r in runs]
    fast, slow = heads[1], heads[0]  # swarm@1 against the first PyVRP run
    lines = [
        "# swarm on 600-node fields from held-out generators (issue 14)",
        "",
        "Nodes covered (of 599; objective `coverage`, unit scores), seed 0, every plan "
        "checked by its own `violations()` and re-timed independently; on each instance "
        "the runs go one after the other in the column order; budget = fraction of the "
        "nearest-neighbour tour, shared by the UAVs; coverage = the best run's share; "
        "load = 1-minute load average at the end of the instance (2 shared cores); "
        "s = seconds the call took.",
        "",
        "| instance | UAVs | budget | coverage | "
        + run_heads(heads)
        + f" | {fast} − {slow} | load |",
        "|---" * (6 + len(heads)) + "|",
    ]
    for r in rows:
        lines.append(
            f"| {r['instance']} | {r['uavs']} | {r['fraction']:.0%} | {r['coverage']:.0%} | "
            + run_cells(r, heads)
            + f" | {r[fast] - r[slow]:+.0f} | {r['load']} |"
        )
    means = " | ".join(f"{mean(r[h] for r in rows):.1f}" for h in heads)
    wins = sum(r[fast] >= r[slow] for r in rows)
    lines += [f"| mean | | | | {means} | | |", "", f"- {fast} >= {slow}: {wins} of {len(rows)}"]
    if "swarm@10" in heads and "pyvrp@30" in heads:
        s10, p30 = mean(r["swarm@10"] for r in rows), mean(r["pyvrp@30"] for r in rows)
        lines.append(f"- swarm@10 > pyvrp@30 on average: {'yes' if s10 > p30 else 'no'} "
                     f"({s10:.1f} vs {p30:.1f})")  # fmt: skip
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = new_parser(__doc__, f"only {', '.join(QUICK)}, and PyVRP@1 s against swarm@1 s")
    args = parser.parse_args()
    names, out = selected_run(parser, args, [i[0] for i in INSTANCES], QUICK)
    runs = QUICK_RUNS if args.quick else RUNS
    rows, tours = run(names, runs)
    write_csv(out, "heldout.csv", rows)
    path = out / "heldout-tours.json"
    write_text_atomic(path, json.dumps({"instances": tours}, separators=(",", ":")) + "\n")
    print(f"wrote {path}")
    write_text(out, "heldout.md", table(rows, runs))


if __name__ == "__main__":
    main()
