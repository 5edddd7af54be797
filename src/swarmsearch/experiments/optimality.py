"""``swarmsearch experiment optimality``: how far the heuristics are from P3's optimum.

For ``runs`` small random instances (the paper's random network on 2000 m x 3000 m)
P3 is solved exactly and every heuristic is run through the front door; the table
holds, per instance and heuristic, the nodes visited by each and the gap.

**Budgets.** The generator's budgets (20-30 min at 10 m/s) let a UAV fly 12-18 km,
far more than a dozen nodes need, so every method would reach full coverage. We keep
the drawn budgets' proportions but scale them so that their mean is
``budget_fraction`` (default 0.5) of the closed nearest-neighbour tour from the source
through all nodes: each UAV could fly about half a tour through everything, but has
to go out from and come back to the corner source. With 12 nodes and 2 UAVs P3's
optimum then visits 50-90 % of the nodes (about 70 % on average): full coverage is
out of reach and the heuristics' choices matter.
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarmsearch.argtypes import positive_float, positive_int
from swarmsearch.atomic import write_text_atomic
from swarmsearch.errors import SwarmSearchError

if TYPE_CHECKING:
    import numpy as np

    from swarmsearch.instance import Instance

# numpy, the generators and the planners are imported inside the functions: this module's
# parser is built at every start of the command line.

#: The heuristics compared with P3's optimum.
HEURISTICS = ("gb", "dp", "cv-opt", "cv-ax")

#: Columns of the CSV table, one row per instance and heuristic.
COLUMNS = (
    "run",
    "nodes",
    "uavs",
    "heuristic",
    "visited",
    "optimum",
    "gap_nodes",
    "gap_pct",
    "p3_status",
    "p3_bound",
    "p3_time",
    "heuristic_time",
    "feasible",
)


def nearest_neighbour_time(instance: Instance) -> float:
    """Flight time of the closed nearest-neighbour tour from the source through all nodes."""
    import numpy as np

    c = instance.cost_matrix()
    left = np.ones(instance.n, dtype=bool)
    here = instance.source
    left[here] = False
    total = 0.0
    while left.any():
        options = np.flatnonzero(left)
        nxt = int(options[np.argmin(c[here, options])])
        total += float(c[here, nxt])
        left[nxt] = False
        here = nxt
    return total + float(c[here, instance.source])


def scaled_instance(
    nodes: int, uavs: int, rng: np.random.Generator, budget_fraction: float = 0.5
) -> Instance:
    """A random instance whose mean budget is ``budget_fraction`` of the NN tour time."""
    import numpy as np

    from swarmsearch import generators

    inst = generators.random(nodes, 2000.0, 3000.0, n_uavs=uavs, rng=rng)
    drawn = np.asarray(inst.budgets)
    scale = budget_fraction * nearest_neighbour_time(inst) / drawn.mean()
    return inst.replace(budgets=(drawn * scale).tolist())


def optimality_rows(
    nodes: int = 12,
    uavs: int = 2,
    runs: int = 20,
    seed: int = 0,
    *,
    budget_fraction: float = 0.5,
    time_limit: float = 60.0,
    heuristics: Sequence[str] = HEURISTICS,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """The table: one row per instance and heuristic (see :data:`COLUMNS`).

    Instance ``r`` is drawn from ``numpy.random.SeedSequence(seed).spawn(runs)[r]``.
    ``gap_nodes`` is P3's optimum minus the nodes the heuristic visits (source
    included), ``gap_pct`` the same in % of the optimum. ``p3_status`` says whether
    P3 was proven optimal within ``time_limit``.
    """
    import numpy as np

    from swarmsearch.planners import plan

    rows = []
    for r, child in enumerate(np.random.SeedSequence(seed).spawn(runs)):
        inst = scaled_instance(nodes, uavs, np.random.default_rng(child), budget_fraction)
        exact = plan(inst, "p3", time_limit=time_limit)
        optimum = len(exact.visited)
        for name in heuristics:
            result = plan(inst, name)
            visited = len(result.visited)
            rows.append(
                {
                    "run": r,
                    "nodes": nodes,
                    "uavs": uavs,
                    "heuristic": name,
                    "visited": visited,
                    "optimum": optimum,
                    "gap_nodes": optimum - visited,
                    "gap_pct": 100.0 * (optimum - visited) / optimum,
                    "p3_status": exact.info.get("status", ""),
                    "p3_bound": exact.info.get("bound"),
                    "p3_time": exact.runtime,
                    "heuristic_time": result.runtime,
                    "feasible": result.is_feasible(),
                }
            )
        if progress is not None:
            progress(r + 1, runs)
    return rows


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Per heuristic: mean and worst gap, in nodes and in %."""
    import numpy as np

    out: dict[str, dict[str, float]] = {}
    for name in dict.fromkeys(row["heuristic"] for row in rows):
        mine = [row for row in rows if row["heuristic"] == name]
        nodes = [float(row["gap_nodes"]) for row in mine]
        pct = [float(row["gap_pct"]) for row in mine]
        out[name] = {
            "mean_nodes": float(np.mean(nodes)),
            "worst_nodes": max(nodes),
            "mean_pct": float(np.mean(pct)),
            "worst_pct": max(pct),
            "optimal_share": sum(g == 0 for g in nodes) / len(nodes),
        }
    return out


def format_summary(rows: Sequence[dict[str, Any]]) -> str:
    """The per-heuristic summary as a text table."""
    lines = [
        f"{'heuristic':<9} {'mean gap':>9} {'worst gap':>10} {'mean %':>8} {'worst %':>8} "
        f"{'optimal':>8}"
    ]
    for name, s in summarise(rows).items():
        lines.append(
            f"{name:<9} {s['mean_nodes']:>9.2f} {s['worst_nodes']:>10.0f} {s['mean_pct']:>7.1f}% "
            f"{s['worst_pct']:>7.1f}% {s['optimal_share']:>8.0%}"
        )
    proven = {(row["run"], row["p3_status"]) for row in rows}
    open_runs = sorted(run for run, status in proven if status != "optimal")
    if open_runs:
        lines.append(f"P3 not proven optimal on runs {open_runs}: gaps there are to the best found")
    return "\n".join(lines)


def write_csv(rows: Sequence[dict[str, Any]], path: str | Path) -> None:
    """Write the table (one row per instance and heuristic)."""
    import io

    buffer = io.StringIO(newline="")
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS)
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(path, buffer.getvalue())


# -- command line -------------------------------------------------------------------------------


def _progress(done: int, total: int) -> None:
    print(f"optimality: instance {done}/{total}", file=sys.stderr, flush=True)


def handler(args: argparse.Namespace) -> int:
    """Run the experiment, print the summary and write the CSV."""
    out = Path(args.output)
    if out.suffix.lower() != ".csv":
        raise SwarmSearchError(f"{out}: the file name must end in .csv")
    if out.is_dir():
        raise SwarmSearchError(f"-o {out}: is a folder; give a file name ending in .csv")
    if args.nodes < 3:
        raise SwarmSearchError(f"--nodes: need at least 3 nodes, got {args.nodes}")
    if args.nodes > 40:
        raise SwarmSearchError(f"--nodes: P3 is limited to 40 nodes, got {args.nodes}")
    rows = optimality_rows(
        args.nodes,
        args.uavs,
        args.runs,
        args.seed,
        budget_fraction=args.budget_fraction,
        time_limit=args.time_limit,
        progress=_progress,
    )
    write_csv(rows, out)
    print(
        f"{args.runs} random instances, {args.nodes} nodes, {args.uavs} UAVs, mean budget "
        f"{args.budget_fraction:g} x the nearest-neighbour tour; gap to P3's optimum in nodes"
    )
    print(format_summary(rows))
    print(f"wrote {out}")
    return 0


def add_parser(group: argparse._SubParsersAction) -> None:
    """Add ``optimality`` to the ``swarmsearch experiment`` subcommands."""
    p = group.add_parser(
        "optimality",
        help="gap of the heuristics to the exact P3 optimum on small random instances",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    p.add_argument("--nodes", type=positive_int, default=12, help="nodes (default 12)")
    p.add_argument("--uavs", type=positive_int, default=2, help="UAVs (default 2)")
    p.add_argument("--runs", type=positive_int, default=20, help="instances (default 20)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument(
        "--budget-fraction",
        type=positive_float,
        default=0.5,
        help="mean budget as a fraction of the nearest-neighbour tour time (default 0.5)",
    )
    p.add_argument(
        "--time-limit", type=positive_float, default=60.0, help="seconds per P3 solve (default 60)"
    )
    p.add_argument("-o", "--output", default="optimality.csv", help="CSV to write")
    p.set_defaults(func=handler)
