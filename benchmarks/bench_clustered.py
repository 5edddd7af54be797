"""Benchmark of ``swarm`` on large clustered orienteering fields against PyVRP (issue 19).

Fields of 1,000-5,000 nodes where one tour visits hundreds of nodes: Gaussian clusters
of varied size and spread (``gauss``) and a drilling-board layout, rows of small dense
clusters of holes (``board``). Scores vary per node and per cluster (rich and poor
clusters), the source is at a corner, and the budget is 30-60 % of a full tour through
every node (estimated by a nearest-neighbour tour, a quick TSP heuristic, from the
source). One or two UAVs (two share the budget: each gets half of it).

For every instance: swarm at 5, 20 and 60 s and PyVRP at 20 s (the registered
planner with a time limit), all on the same instance, one process after the other, plus
swarm's best-so-far at 5/20/60 s from the 60 s run's trace (the improvement curve).
Target: swarm@20 s >= PyVRP@20 s everywhere, and improving from 5 to 60 s. The load
average is recorded at every run (the machine is shared).

Writes ``clustered.md`` and ``clustered.csv`` into a new temporary folder or ``--out
DIR``; ``--write`` replaces the committed ones (a full run only)::

    python benchmarks/bench_clustered.py --quick --out /tmp/cl
    python benchmarks/bench_clustered.py --write
"""

from __future__ import annotations

import os

import numpy as np

from _results import (
    add_limit_options,
    checked_limits,
    new_parser,
    output_dir,
    partial_flags,
    selected,
    write_csv,
    write_text,
)
from swarmsearch.instance import Instance
from swarmsearch.planners import plan
from swarmsearch.planners.swarm import warmup

#: Airspeed of the benchmark UAVs (m/s).
SPEED = 10.0
#: (name, layout, nodes, UAVs, budget fraction of the full tour, seed).
INSTANCES = [
    ("gauss-1000-1", "gauss", 1000, 1, 0.5, 1),
    ("board-1400-1", "board", 1400, 1, 0.5, 2),
    ("gauss-2000-2", "gauss", 2000, 2, 0.4, 3),
    ("board-2500-1", "board", 2500, 1, 0.3, 4),
    ("gauss-3500-1", "gauss", 3500, 1, 0.6, 5),
    ("board-5000-2", "board", 5000, 2, 0.45, 6),
]
QUICK = ["gauss-1000-1", "board-1400-1"]
#: swarm time limits, and PyVRP's.
SWARM_LIMITS, PYVRP_LIMIT = (5.0, 20.0, 60.0), 20.0


def gaussian_field(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points in Gaussian clusters of varied size and spread over ~10 km x 10 km."""
    n_clusters = max(4, n // 50)
    centres = rng.uniform(0, 10_000, size=(n_clusters, 2))
    share = rng.dirichlet(np.full(n_clusters, 0.7))
    counts = np.maximum(1, np.round(share * n).astype(int))
    while counts.sum() > n:
        counts[np.argmax(counts)] -= 1
    counts[np.argmin(counts)] += n - counts.sum()
    spread = rng.uniform(20, 300, size=n_clusters)
    pts = [rng.normal(centres[c], spread[c], size=(counts[c], 2)) for c in range(n_clusters)]
    return np.concatenate(pts)


def board_field(n: int, rng: np.random.Generator) -> np.ndarray:
    """A drilling-board layout: rows of small dense clusters of holes (pads, chips)."""
    per = int(rng.integers(40, 120))
    n_clusters = max(2, n // per)
    cols = max(1, int(np.sqrt(n_clusters * 1.5)))
    pts = []
    left = n
    for c in range(n_clusters):
        r, q = divmod(c, cols)
        centre = np.array([q * 1500.0 + 400 * (r % 2), r * 1800.0])
        m = left if c == n_clusters - 1 else min(left, int(rng.integers(per // 2, 2 * per)))
        left -= m
        if m <= 0:
            continue
        if rng.random() < 0.5:  # a chip: two rows of pins
            side = np.arange(m) // 2
            xy = np.column_stack([side * 5.0, (np.arange(m) % 2) * 30.0])
        else:  # a pad: a small grid of holes
            w = max(1, int(np.sqrt(m)))
            xy = np.column_stack([(np.arange(m) % w) * 8.0, (np.arange(m) // w) * 8.0])
        pts.append(centre + xy + rng.normal(0, 0.5, size=xy.shape))
    return np.concatenate(pts)[:n]


def nn_tour_length(xy: np.ndarray, start: int) -> float:
    """Length of the nearest-neighbour tour from ``start`` through every point and back."""
    n = len(xy)
    free = np.ones(n, dtype=bool)
    free[start] = False
    at, total = start, 0.0
    for _ in range(n - 1):
        d = np.hypot(*(xy - xy[at]).T)
        d[~free] = np.inf
        nxt = int(np.argmin(d))
        total += d[nxt]
        free[nxt] = False
        at = nxt
    return total + float(np.hypot(*(xy[at] - xy[start])))


def scores_for(xy: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Integer scores 1-100: a per-region richness (rich and poor clusters) times noise."""
    anchors = xy[rng.choice(len(xy), size=min(len(xy), 40), replace=False)]
    rich = rng.uniform(0.05, 1.0, size=len(anchors))
    near = np.argmin(((xy[:, None, :] - anchors[None]) ** 2).sum(-1), axis=1)
    return np.clip(np.round(100 * rich[near] * rng.uniform(0.3, 1.0, size=len(xy))), 1, 100)


def make_instance(layout: str, n: int, uavs: int, fraction: float, seed: int) -> Instance:
    """One benchmark field: the source at the bottom-left corner, scores, budgets."""
    rng = np.random.default_rng(seed)
    field = gaussian_field(n - 1, rng) if layout == "gauss" else board_field(n - 1, rng)
    corner = field.min(axis=0) - 100.0
    xy = np.vstack([corner, field])
    scores = scores_for(xy, rng)
    scores[0] = 0
    full = nn_tour_length(xy, 0) / SPEED
    budgets = [fraction * full / uavs] * uavs
    return Instance(xy, source=0, speed=SPEED, budgets=budgets, scores=scores, name=layout)


def best_at(trace: list[list[float]], seconds: float) -> float:
    """Best score in a swarm trace at ``seconds`` since the call began (0 if none)."""
    score = 0.0
    for t, sc, _ in trace:
        if t <= seconds:
            score = max(score, sc)
    return score


def run(names: list[str], limits: tuple[float, ...], pyvrp_limit: float) -> list[dict]:
    warmup()
    rows = []
    for name, layout, n, uavs, fraction, seed in INSTANCES:
        if name not in names:
            continue
        inst = make_instance(layout, n, uavs, fraction, seed)
        row: dict = {"instance": name, "nodes": n, "uavs": uavs, "fraction": fraction}
        p = plan(inst, "pyvrp", rng=0, time_limit=pyvrp_limit)
        assert p.is_feasible(), (name, "pyvrp", p.violations())
        row[f"pyvrp@{pyvrp_limit:g}"] = p.score
        trace: list[list[float]] = []
        for limit in limits:
            p = plan(inst, "swarm", rng=0, time_limit=limit, objective="coverage")
            assert p.is_feasible(), (name, limit, p.violations())
            row[f"swarm@{limit:g}"] = p.score
            row[f"swarm@{limit:g}_s"] = round(p.runtime, 2)
            trace = p.info.get("trace", trace)
        longest = max(limits)
        for t in (1.0, 2.0, *limits):
            if t < longest:
                row[f"curve@{t:g}"] = best_at(trace, t)
        row["load"] = round(os.getloadavg()[0], 2)
        rows.append(row)
        print(row, flush=True)
    return rows


def table(rows: list[dict], limits: tuple[float, ...], pyvrp_limit: float) -> str:
    ref = f"pyvrp@{pyvrp_limit:g}"
    heads = [f"swarm@{t:g}" for t in limits]
    lines = [
        "# swarm on clustered fields (issue 19)",
        "",
        "Score collected (objective `coverage`), seed 0; ratios to PyVRP at "
        f"{pyvrp_limit:g} s on the same instance in the same run (none where PyVRP found "
        "no feasible plan: 0); each swarm column is its own call; curve = the best-so-far "
        f"of the {max(limits):g} s call at 1 / 2 / 5 / 20 s (its trace); load = 1-minute "
        "load average at the end of the instance (2 shared cores).",
        "",
        f"| instance | nodes | UAVs | budget | {ref} | "
        + " | ".join(f"{h} (ratio)" for h in heads)
        + " | curve | load |",
        "|---" * (7 + len(heads)) + "|",
    ]
    for r in rows:
        cells = [f"{r[h]:.0f} ({r[h] / r[ref]:.3f})" if r[ref] else f"{r[h]:.0f}" for h in heads]
        curve = " / ".join(f"{r[k]:.0f}" for k in r if str(k).startswith("curve@"))
        lines.append(
            f"| {r['instance']} | {r['nodes']} | {r['uavs']} | {r['fraction']:.0%} | "
            f"{r[ref]:.0f} | " + " | ".join(cells) + f" | {curve} | {r['load']} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = new_parser(__doc__, f"only {', '.join(QUICK)}")
    add_limit_options(parser, SWARM_LIMITS, PYVRP_LIMIT)
    args = parser.parse_args()
    names = selected(parser, args, [i[0] for i in INSTANCES], QUICK)
    limits = checked_limits(parser, args)
    skipped = partial_flags(args, SWARM_LIMITS, PYVRP_LIMIT)
    out = output_dir(parser, args, skipped)
    rows = run(names, limits, args.pyvrp_limit)
    write_csv(out, "clustered.csv", rows)
    write_text(out, "clustered.md", table(rows, limits, args.pyvrp_limit))


if __name__ == "__main__":
    main()
