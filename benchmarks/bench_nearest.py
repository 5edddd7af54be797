"""GB and DP on the numba grid against the k-d tree, in one process (issue 14).

GB and DP find the nearest unvisited node once a step. Above ``SPATIAL_THRESHOLD`` nodes
(or with ``dense=False``) the grid of buckets in numba (``_nearest.GridNearest``, GB
whole in numba) serves straight legs; before it the scipy k-d tree
(``_nearest.SpatialNearest``, the general fallback) did. Both run here on the same
instances, one after the other in the same process, so a ratio new / old is measured
under the same load. The tours must be equal (else the script fails, exit 1).

Fields: ``bench_large``'s (uniform and clustered, 50 UAVs, 10 m/s) at 20,000, 50,000 and
100,000 nodes, in calm air and in a 4 m/s wind with a 1 s waypoint time. Each timing is
the best of ``--repeat`` runs (the k-d tree: one run above 20,000 nodes, it takes
seconds). Writes ``nearest.md`` and ``nearest.csv`` (``--out DIR``, or ``--write``
for the committed ones; ``--quick``: the 20,000-node fields only)::

    nice -n 10 python benchmarks/bench_nearest.py --write
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any

from _results import add_options, output_dir, write_csv, write_text
from bench_large import make_instance

CASES = [(field, n) for n in (20_000, 50_000, 100_000) for field in ("uniform", "clustered")]
QUICK_CASES = [("uniform", 20_000), ("clustered", 20_000)]
UAVS = 50
MODELS: dict[str, dict[str, Any]] = {
    "calm": {},
    "wind": {"wind": (3.0, -2.65), "waypoint_time": 1.0},
}


def _best(method: Any, inst: Any, repeat: int) -> tuple[float, Any]:
    """The least seconds of ``repeat`` calls ``method(inst, dense=False)`` and its output."""
    best, out = float("inf"), None
    for _ in range(repeat):
        began = time.perf_counter()
        out = method(inst, dense=False)
        best = min(best, time.perf_counter() - began)
    return best, out


def measure(cases: list[tuple[str, int]], repeat: int) -> list[dict[str, Any]]:
    """One row per (field, nodes, flight model, method): seconds new and old, equal tours."""
    from swarmsearch.planners import _nearest
    from swarmsearch.planners.greedy import dual_path, greedy_best
    from swarmsearch.planners.swarm import warmup

    warmup()  # numba's cache loaded (or compiled) before anything is timed
    rows = []
    for field, n in cases:
        base = make_instance(field, n, UAVS)
        for model, change in MODELS.items():
            inst = base.replace(**change)
            for name, method in (("gb", greedy_best), ("dp", dual_path)):
                _nearest.USE_GRID = True
                new_s, new = _best(method, inst, repeat)
                _nearest.USE_GRID = False
                old_s, old = _best(method, inst, 1 if n > 20_000 else repeat)
                _nearest.USE_GRID = True
                row = {
                    "field": field,
                    "nodes": n,
                    "uavs": UAVS,
                    "model": model,
                    "method": name,
                    "visited": sum(len(t) - 2 for t in new.tours),
                    "old_s": round(old_s, 4),
                    "new_s": round(new_s, 4),
                    "new_over_old": round(new_s / old_s, 4),
                    "same_tours": new.tours == old.tours,
                    "load": round(os.getloadavg()[0], 2),
                }
                rows.append(row)
                print(row, flush=True)
    return rows


def report(rows: list[dict[str, Any]], command: str, minutes: float) -> str:
    lines = [
        "# GB and DP: numba grid against the k-d tree (issue 14)",
        "",
        f"Command: `{command}` ({minutes:.1f} min wall, 2 shared cores). Fields of "
        f"`bench_large.py`, {UAVS} UAVs; wind: 4 m/s and a 1 s waypoint time. old = "
        "`SpatialNearest` (scipy k-d tree, Python loop), new = `GridNearest` (numba grid; "
        "GB whole in numba, DP's loop in Python); the same process, one after the other; "
        "best of the repeats; load = 1-minute load average after the row.",
        "",
        "| field | nodes | model | method | visited | old s | new s | new / old | same tours "
        "| load |",
        "|---" * 10 + "|",
    ]
    for r in rows:
        lines.append(
            f"| {r['field']} | {r['nodes']:,} | {r['model']} | {r['method']} | "
            f"{r['visited']:,} | {r['old_s']:.3f} | {r['new_s']:.3f} | "
            f"**{r['new_over_old']:.3f}** | {'yes' if r['same_tours'] else '**no**'} | "
            f"{r['load']} |"
        )
    same = all(r["same_tours"] for r in rows)
    lines += ["", f"- the same tours on every row: **{'yes' if same else 'no'}**"]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_options(parser)
    parser.add_argument("--quick", action="store_true", help="the 20,000-node fields only")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each timing (1-20)")
    args = parser.parse_args(argv)
    if not 1 <= args.repeat <= 20:
        parser.error("--repeat must be between 1 and 20")
    folder = output_dir(
        parser,
        args,
        [f for f, on in (("--quick", args.quick), ("--repeat", args.repeat != 3)) if on],
    )
    began = time.perf_counter()
    rows = measure(QUICK_CASES if args.quick else CASES, args.repeat)
    command = "python benchmarks/bench_nearest.py " + " ".join(argv or sys.argv[1:])
    minutes = (time.perf_counter() - began) / 60
    write_text(folder, "nearest.md", report(rows, command.strip(), minutes))
    write_csv(folder, "nearest.csv", rows)
    if not all(r["same_tours"] for r in rows):
        print("the grid's tours differ from the k-d tree's", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
