"""Benchmark of ``swarm`` against PyVRP on hard 600-node fields (issue 14, search strength).

Fields of 600 nodes (the source included) from this script's own generators, broader than
the paper's: uniform random, Gaussian clusters, corridors (a narrow band along an L or an
S), uniform with holes (large empty disks) and a grid. The source is at a corner, the
UAVs fly at 10 m/s, every node scores 1 (objective ``coverage`` for swarm, prize 1 for
PyVRP), and 3 or 4 UAVs share a budget that is a fraction of the nearest-neighbour tour
through every node from the source (each UAV gets ``fraction * tour / UAVs``): tight
enough that 55-90 % of the nodes are covered.

For every instance, one after the other on the same instance: PyVRP at 10 s, swarm at
1 s, swarm at 10 s, PyVRP at 30 s (each plan checked with its own
:meth:`~swarmsearch.plan.Plan.violations`; an infeasible plan counts as 0). Targets:
swarm@1 s >= PyVRP@10 s on every instance, swarm@10 s > PyVRP@30 s on average. The load
average is recorded per instance (the machine is shared).

Writes ``hard.md`` and ``hard.csv`` into a new temporary folder or ``--out DIR``;
``--write`` replaces the committed ones (a full run only)::

    python benchmarks/bench_hard.py --quick --out /tmp/hard
    python benchmarks/bench_hard.py --write
"""

from __future__ import annotations

import os
from statistics import mean

import numpy as np

from _results import new_parser, run_cells, run_heads, selected_run, write_csv, write_text
from bench_clustered import nn_tour_length  # one nearest-neighbour tour for both benchmarks
from swarmsearch.instance import Instance
from swarmsearch.planners import plan
from swarmsearch.planners.swarm import warmup

#: Airspeed of the benchmark UAVs (m/s), nodes per field (the source included).
SPEED, NODES = 10.0, 600
#: Side of the square the fields lie in (m).
SIDE = 3000.0
#: (name, layout, UAVs, budget fraction of the nearest-neighbour tour, seed).
INSTANCES = [
    ("uniform-3a", "uniform", 3, 0.5, 1),
    ("uniform-3b", "uniform", 3, 0.7, 2),
    ("uniform-4a", "uniform", 4, 0.55, 3),
    ("uniform-4b", "uniform", 4, 0.7, 4),
    ("gauss-3", "gauss", 3, 0.55, 5),
    ("gauss-4", "gauss", 4, 0.7, 6),
    ("corridor-L-3", "corridor-L", 3, 0.85, 7),
    ("corridor-S-4", "corridor-S", 4, 0.95, 8),
    ("holes-3", "holes", 3, 0.55, 9),
    ("holes-4", "holes", 4, 0.7, 10),
    ("grid-3", "grid", 3, 0.6, 11),
    ("grid-4", "grid", 4, 0.75, 12),
]
QUICK = ["uniform-3a", "uniform-4b", "corridor-S-4"]
#: (planner, time limit) in the order they run on each instance.
RUNS = [("pyvrp", 10.0), ("swarm", 1.0), ("swarm", 10.0), ("pyvrp", 30.0)]


def uniform_field(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points uniform in the square."""
    return rng.uniform(0, SIDE, size=(n, 2))


def gaussian_field(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points in 6-14 Gaussian clusters of varied size and spread."""
    k = int(rng.integers(6, 15))
    centres = rng.uniform(0.1 * SIDE, 0.9 * SIDE, size=(k, 2))
    counts = rng.multinomial(n, rng.dirichlet(np.full(k, 1.5)))
    spread = rng.uniform(60, 350, size=k)
    pts = [rng.normal(centres[c], spread[c], size=(counts[c], 2)) for c in range(k)]
    return np.concatenate(pts)


def corridor_field(n: int, rng: np.random.Generator, shape: str) -> np.ndarray:
    """``n`` points in a band 150-300 m wide along an L or an S (a valley, a road, a river)."""
    if shape == "L":
        corners = np.array([[0, 0], [SIDE, 0], [SIDE, SIDE]], dtype=float)
    else:
        corners = np.array([[0, 0], [SIDE, 0], [SIDE, SIDE / 2], [0, SIDE / 2], [0, SIDE]])
    legs = np.diff(corners, axis=0)
    lengths = np.hypot(*legs.T)
    along = rng.uniform(0, lengths.sum(), size=n)
    leg = np.minimum(np.searchsorted(np.cumsum(lengths), along), len(legs) - 1)
    offset = along - np.concatenate([[0.0], np.cumsum(lengths)[:-1]])[leg]
    unit = legs[leg] / lengths[leg, None]
    normal = np.column_stack([-unit[:, 1], unit[:, 0]])
    width = rng.uniform(150, 300)
    side = rng.uniform(-width / 2, width / 2, size=n)
    return corners[leg] + unit * offset[:, None] + normal * side[:, None]


def holes_field(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points uniform in the square outside 3-5 large empty disks (lakes, built-up)."""
    k = int(rng.integers(3, 6))
    centres = rng.uniform(0.15 * SIDE, 0.85 * SIDE, size=(k, 2))
    radii = rng.uniform(0.12 * SIDE, 0.2 * SIDE, size=k)
    out = np.empty((0, 2))
    while len(out) < n:
        pts = rng.uniform(0, SIDE, size=(2 * n, 2))
        inside = (np.hypot(*(pts[:, None, :] - centres[None]).transpose(2, 0, 1)) < radii).any(1)
        out = np.vstack([out, pts[~inside]])
    return out[:n]


def grid_field(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points of a 20 x 30 grid over 2 km x 3 km (random points of it left out)."""
    xs, ys = np.meshgrid(np.linspace(0, 2000, 20), np.linspace(0, 3000, 30))
    pts = np.column_stack([xs.ravel(), ys.ravel()])
    return pts[np.sort(rng.choice(len(pts), size=n, replace=False))]


def make_instance(
    layout: str, uavs: int, fraction: float, seed: int, nodes: int = NODES
) -> Instance:
    """One benchmark field of ``nodes`` nodes: the source 100 m off the bottom-left corner,
    unit scores (``bench_scale.py`` uses it with more nodes, in the same square)."""
    rng = np.random.default_rng(seed)
    n = nodes - 1
    if layout == "uniform":
        field = uniform_field(n, rng)
    elif layout == "gauss":
        field = gaussian_field(n, rng)
    elif layout.startswith("corridor-"):
        field = corridor_field(n, rng, layout.split("-")[1])
    elif layout == "holes":
        field = holes_field(n, rng)
    else:
        field = grid_field(n, rng)
    xy = np.vstack([field.min(axis=0) - 100.0, field])
    scores = np.ones(nodes)
    scores[0] = 0.0
    full = nn_tour_length(xy, 0) / SPEED
    budgets = [fraction * full / uavs] * uavs
    return Instance(xy, source=0, speed=SPEED, budgets=budgets, scores=scores, name=layout)


def key(method: str, limit: float) -> str:
    return f"{method}@{limit:g}"


def run(names: list[str]) -> list[dict]:
    warmup()
    rows = []
    for name, layout, uavs, fraction, seed in INSTANCES:
        if name not in names:
            continue
        inst = make_instance(layout, uavs, fraction, seed)
        row: dict = {"instance": name, "uavs": uavs, "fraction": fraction}
        for method, limit in RUNS:
            options = {"objective": "coverage"} if method == "swarm" else {}
            p = plan(inst, method, rng=0, time_limit=limit, **options)
            bad = p.violations()
            if bad:
                print(f"{name} {key(method, limit)}: infeasible plan, counted as 0: {bad[0]}")
            row[key(method, limit)] = 0.0 if bad else p.score
            row[key(method, limit) + "_s"] = round(p.runtime, 2)
        row["coverage"] = round(max(row[key(*r)] for r in RUNS) / (NODES - 1), 3)
        row["load"] = round(os.getloadavg()[0], 2)
        rows.append(row)
        print(row, flush=True)
    return rows


def checks(rows: list[dict]) -> tuple[bool, bool, float, float]:
    """(swarm@1 >= PyVRP@10 everywhere, mean swarm@10 > mean PyVRP@30, the two means)."""
    first = all(r["swarm@1"] >= r["pyvrp@10"] for r in rows)
    s10, p30 = mean(r["swarm@10"] for r in rows), mean(r["pyvrp@30"] for r in rows)
    return first, s10 > p30, s10, p30


def table(rows: list[dict]) -> str:
    heads = [key(*r) for r in RUNS]
    first, second, s10, p30 = checks(rows)
    lines = [
        "# swarm on hard 600-node fields (issue 14)",
        "",
        "Nodes covered (of 599; objective `coverage`, unit scores), seed 0, every plan "
        "checked by its own `violations()`; on each instance the runs go one after the "
        "other in the column order; budget = fraction of the nearest-neighbour tour, "
        "shared by the UAVs; coverage = the best run's share; load = 1-minute load average "
        "at the end of the instance (2 shared cores); s = seconds the call took.",
        "",
        "| instance | UAVs | budget | coverage | "
        + run_heads(heads)
        + " | swarm@1 − pyvrp@10 | swarm@10 − pyvrp@30 | load |",
        "|---" * (7 + len(heads)) + "|",
    ]
    for r in rows:
        lines.append(
            f"| {r['instance']} | {r['uavs']} | {r['fraction']:.0%} | {r['coverage']:.0%} | "
            + run_cells(r, heads)
            + f" | {r['swarm@1'] - r['pyvrp@10']:+.0f} | {r['swarm@10'] - r['pyvrp@30']:+.0f}"
            + f" | {r['load']} |"
        )
    means = " | ".join(f"{mean(r[h] for r in rows):.1f}" for h in heads)
    lines += [
        f"| mean | | | | {means} | | | |",
        "",
        f"- swarm@1 s >= PyVRP@10 s on every instance: **{'yes' if first else 'no'}** "
        f"({sum(r['swarm@1'] >= r['pyvrp@10'] for r in rows)} of {len(rows)})",
        f"- swarm@10 s > PyVRP@30 s on average: **{'yes' if second else 'no'}** "
        f"({s10:.1f} vs {p30:.1f})",
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = new_parser(__doc__, f"only {', '.join(QUICK)}")
    args = parser.parse_args()
    names, out = selected_run(parser, args, [i[0] for i in INSTANCES], QUICK)
    rows = run(names)
    write_csv(out, "hard.csv", rows)
    write_text(out, "hard.md", table(rows))


if __name__ == "__main__":
    main()
