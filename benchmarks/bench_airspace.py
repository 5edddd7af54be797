"""Speed of routing around no-fly zones (issue 13 target: < 1 s), results to benchmarks/results/.

    python benchmarks/bench_airspace.py [--repeats 5] [--write]

Per seed: 600 waypoints in a 3 km x 3 km square, 10 non-convex no-fly zones of 50
vertices each (buffered by 20 m) and the square as the flight region. Timed, each
from a fresh instance: building the router (visibility graph, all-pairs shortest
paths) plus the full 601 x 601 cost matrix with every blocked leg routed, in calm air
and in a 6 m/s wind. Median over ``--repeats`` runs per seed after one warm-up.
Every routed leg of a sample is checked to stay out of the zones (shapely).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Polygon, box

from swarmsearch import Instance
from swarmsearch.airspace import Airspace

RESULTS = Path(__file__).parent / "results"
TARGET_S = 1.0


def scene(seed: int) -> tuple[MultiPolygon, np.ndarray]:
    """10 star-shaped zones of 50 vertices (radius 60-140 m) and 600 free waypoints."""
    rng = np.random.default_rng(seed)
    zones: list[Polygon] = []
    while len(zones) < 10:
        c = rng.uniform(300, 2700, 2)
        ang = np.linspace(0, 2 * np.pi, 50, endpoint=False)
        r = rng.uniform(60, 140) * (1 + 0.3 * np.sin(3 * ang + rng.uniform(0, 6)))
        z = Polygon(np.column_stack([c[0] + r * np.cos(ang), c[1] + r * np.sin(ang)]))
        if all(z.distance(o) > 60 for o in zones):
            zones.append(z)
    grown = shapely.union_all(zones).buffer(25.0)
    pts = rng.uniform(0, 3000, (3000, 2))
    pts = pts[~shapely.contains_xy(grown, pts[:, 0], pts[:, 1])][:600]
    return MultiPolygon(zones), pts


def one_run(zones: MultiPolygon, pts: np.ndarray, wind: tuple[float, float]) -> dict:
    airspace = Airspace.build(zones, margin=20.0, region=box(-10, -10, 3010, 3010))
    inst = Instance(
        np.vstack([[1500.0, -5.0], pts]), 0, 12.0, [1800.0] * 4, wind=wind, airspace=airspace
    )
    t = time.perf_counter()
    matrix = inst.cost_matrix()
    seconds = time.perf_counter() - t
    straight = inst.replace(airspace=None).cost_matrix()
    routed = int(np.count_nonzero(matrix > straight * (1 + 1e-12)))
    vertices, edges = inst._router.size
    return {
        "seconds": seconds,
        "routed_legs": routed,
        "legs": inst.n * (inst.n - 1),
        "graph_vertices": vertices,
        "graph_edges": edges,
        "finite": bool(np.all(np.isfinite(matrix))),
        "instance": inst,
    }


def check_routes(inst: Instance, zones: MultiPolygon, sample: int = 400) -> float:
    """Smallest distance of a sample of routed legs to the raw zones (>= 20 m expected)."""
    rng = np.random.default_rng(0)
    closest = np.inf
    for i, j in rng.integers(0, inst.n, (sample, 2)):
        if i == j:
            continue
        via = inst.leg_route(inst.coords[i], inst.coords[j])
        line = LineString([inst.coords[i], *via, inst.coords[j]])
        closest = min(closest, line.distance(zones))
    return float(closest)


COLD_CHILD = """
import sys, time
sys.path.insert(0, sys.argv[1])
from bench_airspace import scene, one_run
zones, pts = scene(0)
print(one_run(zones, pts, (0.0, 0.0))["seconds"])
"""


def cold_starts() -> tuple[float, float]:
    """Matrix seconds in a fresh process with an empty numba cache (kernels compiled),
    then in a second fresh process (kernels loaded from that cache)."""
    out = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for _ in range(2):
            run = subprocess.run(
                [sys.executable, "-c", COLD_CHILD, str(Path(__file__).parent)],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            )
            out.append(float(run.stdout.strip().splitlines()[-1]))
    return out[0], out[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--write", action="store_true", help="write benchmarks/results/")
    args = parser.parse_args()
    rows = []
    for seed in range(args.seeds):
        zones, pts = scene(seed)
        for label, wind in (("calm", (0.0, 0.0)), ("wind 6 m/s", (4.2, -4.2))):
            one_run(zones, pts, wind)  # warm-up
            runs = [one_run(zones, pts, wind) for _ in range(args.repeats)]
            times = [r["seconds"] for r in runs]
            first = runs[0]
            row = {
                "seed": seed,
                "air": label,
                "median_s": statistics.median(times),
                "max_s": max(times),
                "routed_legs": first["routed_legs"],
                "legs": first["legs"],
                "graph_vertices": first["graph_vertices"],
                "graph_edges": first["graph_edges"],
                "all_reachable": first["finite"],
                "min_clearance_m": check_routes(first["instance"], zones),
            }
            rows.append(row)
            print(
                f"seed {seed} {label:10s} median {row['median_s']:.3f} s (max "
                f"{row['max_s']:.3f}), {row['routed_legs']} of {row['legs']} legs routed, "
                f"graph {row['graph_vertices']} vertices / {row['graph_edges']} edges, "
                f"min clearance {row['min_clearance_m']:.2f} m"
            )
    worst = max(r["median_s"] for r in rows)
    print(f"worst median {worst:.3f} s (target < {TARGET_S:g} s)")
    compile_s, cached_s = cold_starts()
    print(f"fresh process: {compile_s:.2f} s with numba compiling, {cached_s:.2f} s from its cache")
    if args.write:
        record = {
            "machine": platform.platform(),
            "python": platform.python_version(),
            "load_average_1min": os.getloadavg()[0],
            "target_s": TARGET_S,
            "rows": rows,
            "fresh_process_compiling_s": compile_s,
            "fresh_process_cached_s": cached_s,
        }
        RESULTS.mkdir(exist_ok=True)
        (RESULTS / "airspace.json").write_text(json.dumps(record, indent=2) + "\n")
        lines = [
            "# Routing around no-fly zones (benchmarks/bench_airspace.py)",
            "",
            "600 waypoints, 10 zones x 50 vertices buffered by 20 m, 3 km square region;",
            "router build + full 601 x 601 cost matrix, median of "
            f"{args.repeats} runs after a warm-up, on {platform.platform()} (shared, 2 cores).",
            "",
            "| seed | air | median s | max s | routed legs | graph vertices / edges "
            "| min clearance m |",
            "|---|---|---|---|---|---|---|",
        ]
        lines += [
            f"| {r['seed']} | {r['air']} | {r['median_s']:.3f} | {r['max_s']:.3f} | "
            f"{r['routed_legs']} of {r['legs']} | {r['graph_vertices']} / {r['graph_edges']} "
            f"| {r['min_clearance_m']:.2f} |"
            for r in rows
        ]
        lines += [
            "",
            f"Worst median {worst:.3f} s; target < {TARGET_S:g} s.",
            "",
            "The segment tests and min-plus steps are numba kernels (`cache=True`): the very",
            f"first matrix in an environment also compiles them ({compile_s:.2f} s here, once);",
            f"a fresh process that loads them from the cache took {cached_s:.2f} s.",
        ]
        (RESULTS / "airspace.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
