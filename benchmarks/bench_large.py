"""Benchmark of ``swarm`` at 20,000 to 100,000 waypoints (issue 14, "Scale to 100,000").

Above :data:`~swarmsearch.planners._swarm_large.LARGE_NODES` nodes ``swarm`` plans region
by region (:mod:`swarmsearch.planners._swarm_large`). Target: at 50,000 and 100,000
nodes with 50 UAVs, a feasible plan within the limit, coverage >= 1.15 x GB's, peak
memory < 4 GiB.

Fields: uniform, and clustered (Gaussian clusters of ~500 nodes, sigma 2 % of the side,
centres uniform), in a square of side ``20 m x sqrt(n)``; the source at the bottom-left
corner; speed 10 m/s; unit scores. Budget rule: every UAV gets ``FRACTION`` x the
estimated length of a tour through every node (Beardwood-Halton-Hammersley,
``0.7124 sqrt(n A)``) / (UAVs x speed), ``FRACTION`` 1.0 (uniform) and 1.1 (clustered):
GB covers ~40 % at 20,000 nodes and 50 UAVs to ~65-75 % at 100,000 (calibrated on GB).

Every run (GB, and swarm at each limit, objective ``coverage``) is its own subprocess,
so its peak RSS (``ru_maxrss``) is its own (it includes Python, numpy, numba and the
kernels' warm-up). Every plan is checked by ``Plan.violations()`` and for duplicate
visits across UAVs; an infeasible plan counts as 0. The load average is recorded.

Writes ``large.md`` and ``large.csv`` into a new temporary folder or ``--out DIR``;
``--write`` replaces the committed ones (a full run only)::

    nice -n 10 python benchmarks/bench_large.py --out /tmp/large
    nice -n 10 python benchmarks/bench_large.py --write
    python benchmarks/bench_large.py --quick --out /tmp/q   # 12,000 nodes, 3 s (a test)
    nice -n 10 python benchmarks/bench_large.py --case clustered:100000:50@30 --out /tmp/c

``--case FIELD:NODES:UAVS@LIMIT`` (repeatable) runs only those cases (GB, then swarm at
that limit); besides the two fields above it takes three for checking the decomposition
by hand, not in a full run: ``varied`` (~n/400 clusters of log-normal sizes, sigma 0.5-4 %
of the side), ``corridors`` (12 straight strips 1 % of the side wide) and ``holes``
(uniform but for 10 empty discs of radius 8-18 % of the side).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time
from typing import Any

import numpy as np

from _results import add_options, output_dir, write_csv, write_text

#: (field, nodes, UAVs) of a full run.
CASES = [
    ("uniform", 20_000, 10),
    ("uniform", 20_000, 50),
    ("clustered", 20_000, 50),
    ("uniform", 50_000, 50),
    ("clustered", 50_000, 50),
    ("uniform", 100_000, 50),
    ("clustered", 100_000, 50),
]
#: swarm's time limits by size (s): 20,000-node cases at 30 s only, to keep the run short.
LIMITS: dict[int, tuple[float, ...]] = {
    20_000: (30.0,),
    50_000: (30.0, 60.0),
    100_000: (30.0, 60.0, 120.0),
}
QUICK_CASES = [("uniform", 12_000, 8), ("clustered", 12_000, 8)]
QUICK_LIMITS: dict[int, tuple[float, ...]] = {12_000: (3.0,)}
SPEED, SPACING = 10.0, 20.0
#: Budget fraction per field (GB covers ~55-75 % at 50,000 nodes and 50 UAVs). The last
#: three are not in a full run: fields to check the decomposition on by hand (``--case``).
FRACTION = {"uniform": 1.0, "clustered": 1.1, "varied": 1.1, "corridors": 1.0, "holes": 1.0}
#: The issue's target: swarm's coverage at least this many times GB's.
TARGET = 1.15


def make_instance(field: str, n: int, uavs: int, seed: int = 0) -> Any:
    """One benchmark field (see the module docstring)."""
    from swarmsearch.instance import Instance

    rng = np.random.default_rng(seed)
    side = SPACING * math.sqrt(n)
    m = n - 1
    if field == "uniform":
        pts = rng.uniform(0.0, side, size=(m, 2))
    elif field == "clustered":
        centres = rng.uniform(0.0, side, size=(max(1, n // 500), 2))
        which = rng.integers(0, len(centres), size=m)
        pts = np.clip(centres[which] + rng.normal(0.0, 0.02 * side, size=(m, 2)), 0.0, side)
    elif field == "varied":  # ~n/400 clusters, sizes log-normal, sigma 0.5-4 % of the side
        k = max(1, n // 400)
        centres = rng.uniform(0.0, side, size=(k, 2))
        share = rng.lognormal(0.0, 1.2, size=k)
        which = rng.choice(k, size=m, p=share / share.sum())
        sigma = rng.uniform(0.005, 0.04, size=k) * side
        pts = centres[which] + rng.normal(0.0, 1.0, size=(m, 2)) * sigma[which, None]
    elif field == "corridors":  # 12 straight corridors (roads, rivers), 1 % of the side wide
        a, b = rng.uniform(0.0, side, size=(2, 12, 2))
        which = rng.integers(0, 12, size=m)
        t = rng.uniform(0.0, 1.0, size=(m, 1))
        pts = a[which] + t * (b[which] - a[which]) + rng.normal(0.0, 0.01 * side, size=(m, 2))
    elif field == "holes":  # uniform but for 10 empty discs (lakes), radius 8-18 % of the side
        centres = rng.uniform(0.0, side, size=(10, 2))
        radius = rng.uniform(0.08, 0.18, size=10) * side
        kept: list[np.ndarray] = []
        while sum(len(c) for c in kept) < m:
            draw = rng.uniform(0.0, side, size=(m, 2))
            dry = np.ones(len(draw), dtype=bool)
            for c, r in zip(centres, radius):
                dry &= np.hypot(*(draw - c).T) > r
            kept.append(draw[dry])
        pts = np.vstack(kept)[:m]
    else:
        raise ValueError(f"unknown field {field!r}: one of {', '.join(FRACTION)}")
    pts = np.clip(pts, 0.0, side)
    coords = np.vstack([[0.0, 0.0], pts])
    budget = FRACTION[field] * 0.7124 * math.sqrt(n) * side / (uavs * SPEED)
    return Instance(coords, source=0, speed=SPEED, budgets=[budget] * uavs, name=f"{field}-{n}")


def one_run(spec: dict[str, Any]) -> dict[str, Any]:
    """Plan one case in this process (the child's side) and measure it."""
    from swarmsearch.planners import plan
    from swarmsearch.planners.swarm import warmup

    inst = make_instance(spec["field"], spec["nodes"], spec["uavs"])
    if spec["method"] == "swarm":
        warmup()
        options: dict[str, Any] = {"time_limit": spec["limit"], "objective": "coverage"}
    else:
        options = {}
    began = time.perf_counter()
    p = plan(inst, spec["method"], rng=0, **options)
    wall = time.perf_counter() - began
    bad = p.violations()
    inner = [v for t in p.tours for v in t[1:-1]]
    if len(inner) != len(set(inner)):
        bad.append("a node is visited twice")
    if bad:
        print(f"{spec}: infeasible plan, counted as 0: {bad[0]}", file=sys.stderr)
    info = p.info
    return {
        "covered": 0 if bad else len(p.visited) - 1,
        "wall_s": round(wall, 2),
        "rss_gib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, 3),
        "feasible": not bad,
        "regions": int(info.get("decomposed", 0)),
        "kept_gb": int(info.get("kept_gb", 0)),
        "gb_s": float(info.get("gb_seconds", float("nan"))),
        "load": round(os.getloadavg()[0], 2),
    }


def spawn(spec: dict[str, Any]) -> dict[str, Any]:
    """Run :func:`one_run` in a fresh interpreter (its own peak RSS)."""
    env = dict(os.environ)
    out = subprocess.run(
        [sys.executable, __file__, "--child", json.dumps(spec)],
        capture_output=True,
        text=True,
        check=False,
        env=env,
    )
    if out.returncode != 0:
        raise RuntimeError(f"{spec}: the run failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def run(cases: list[tuple[str, int, int]], limits: dict[int, tuple[float, ...]]) -> list[dict]:
    rows = []
    for field, n, uavs in cases:
        base = {"field": field, "nodes": n, "uavs": uavs}
        gb = spawn({**base, "method": "gb"})
        for limit in limits[n]:
            sw = spawn({**base, "method": "swarm", "limit": limit})
            ratio = sw["covered"] / gb["covered"] if gb["covered"] else float("nan")
            row = {
                **base,
                "gb_covered": gb["covered"],
                "gb_coverage": round(gb["covered"] / (n - 1), 4),
                "gb_s": gb["wall_s"],
                "gb_rss_gib": gb["rss_gib"],
                "limit_s": limit,
                "swarm_covered": sw["covered"],
                "swarm_coverage": round(sw["covered"] / (n - 1), 4),
                "ratio": round(ratio, 4),
                "wall_s": sw["wall_s"],
                "wall_over_limit": round(sw["wall_s"] / limit, 4),
                "rss_gib": sw["rss_gib"],
                "feasible": gb["feasible"] and sw["feasible"],
                "regions": sw["regions"],
                "kept_gb": sw["kept_gb"],
                "gb_in_swarm_s": sw["gb_s"],
                "load": sw["load"],
            }
            rows.append(row)
            print(row, flush=True)
    return rows


def allowed(limit: float) -> float:
    """The longest wall time the contract allows for ``limit``."""
    return limit + max(0.05 * limit, 0.05)


def report(rows: list[dict], command: str, minutes: float) -> str:
    lines = [
        "# swarm at 20,000-100,000 waypoints (issue 14)",
        "",
        f"Command: `{command}` ({minutes:.1f} min wall, 2 shared cores). Fields: uniform and "
        "clustered (Gaussian clusters of ~500 nodes), side 20 m x sqrt(n), source at a "
        "corner, 10 m/s, unit scores; budget per UAV = "
        f"{FRACTION['uniform']:g} (uniform) or {FRACTION['clustered']:g} (clustered) x "
        "0.7124 sqrt(n A) / (UAVs x 10 m/s). Objective `coverage`; covered = nodes visited "
        "(source excluded), 0 if the plan fails `Plan.violations()` or visits a node twice. "
        "Each run in its own process: RSS = its peak `ru_maxrss` (Python, numpy, numba "
        "included); load = 1-minute load average after the run. regions = searched "
        "regions (angular sectors from the source, one per UAV, grouped; kept = regions "
        "not searched for lack of time, or whose search did not beat their tours); "
        "gb in swarm = seconds of the call spent in GB before the regions.",
        "",
        "| field | nodes | UAVs | GB covered (%, s) | limit | swarm covered (%) | swarm / GB "
        "| wall s (/ limit) | RSS GiB | regions (kept) | gb in swarm s | load |",
        "|---" * 12 + "|",
    ]
    for r in rows:
        lines.append(
            f"| {r['field']} | {r['nodes']:,} | {r['uavs']} | {r['gb_covered']:,} "
            f"({r['gb_coverage']:.1%}, {r['gb_s']:.1f}) | {r['limit_s']:g} | "
            f"{r['swarm_covered']:,} ({r['swarm_coverage']:.1%}) | **{r['ratio']:.3f}** | "
            f"{r['wall_s']:.2f} ({r['wall_over_limit']:.3f}) | {r['rss_gib']:.2f} | "
            f"{r['regions']} ({r['kept_gb']}) | {r['gb_in_swarm_s']:.1f} | {r['load']} |"
        )
    big = [r for r in rows if r["nodes"] >= 50_000]
    on_time = all(r["wall_s"] <= allowed(r["limit_s"]) for r in rows)
    lines += [
        "",
        f"- every plan feasible: **{'yes' if all(r['feasible'] for r in rows) else 'no'}**",
        f"- every swarm call within limit + max(5 %, 50 ms): **{'yes' if on_time else 'no'}**",
        f"- peak RSS: **{max(r['rss_gib'] for r in rows):.2f} GiB** (target < 4 GiB)",
    ]
    if big:
        met = [r for r in big if r["ratio"] >= TARGET]
        lines.append(
            f"- swarm >= {TARGET} x GB at 50,000 and 100,000 nodes: {len(met)} of {len(big)} "
            "runs ("
            + ", ".join(
                f"{r['field']} {r['nodes']:,} @{r['limit_s']:g} s: {r['ratio']:.3f}" for r in big
            )
            + ")"
        )
    return "\n".join(lines) + "\n"


def parse_case(parser: argparse.ArgumentParser, text: str) -> tuple[tuple[str, int, int], float]:
    """``FIELD:NODES:UAVS@LIMIT`` as ((field, nodes, UAVs), limit); a bad one exits 2."""
    try:
        head, limit_text = text.split("@")
        field, nodes_text, uavs_text = head.split(":")
        nodes, uavs, limit = int(nodes_text), int(uavs_text), float(limit_text)
    except ValueError:
        parser.error(
            f"--case {text!r}: expected FIELD:NODES:UAVS@LIMIT, e.g. clustered:100000:50@30"
        )
    if field not in FRACTION:
        parser.error(f"--case {text!r}: field must be one of {', '.join(FRACTION)}")
    if not 2 <= nodes <= 100_000 or not 1 <= uavs <= 1000:
        parser.error(f"--case {text!r}: nodes 2-100000, UAVs 1-1000")
    if not (math.isfinite(limit) and 0.0 < limit <= 3600.0):
        parser.error(f"--case {text!r}: the limit must be in (0, 3600] s")
    return (field, nodes, uavs), limit


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_options(parser)
    parser.add_argument(
        "--quick", action="store_true", help="two 12,000-node fields at 3 s (for the test)"
    )
    parser.add_argument(
        "--case",
        action="append",
        metavar="FIELD:NODES:UAVS@LIMIT",
        help=f"run only this case (repeatable), e.g. clustered:100000:50@30; FIELD one of "
        f"{', '.join(FRACTION)}",
    )
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child is not None:
        print(json.dumps(one_run(json.loads(args.child))))
        return 0
    if args.quick and args.case:
        parser.error("--quick and --case: choose one")
    picked = [parse_case(parser, text) for text in args.case or []]
    skipped = ["--quick"] if args.quick else ["--case"] if picked else []
    folder = output_dir(parser, args, skipped)
    began = time.perf_counter()
    if picked:
        rows = [row for case, limit in picked for row in run([case], {case[1]: (limit,)})]
    else:
        cases, limits = (QUICK_CASES, QUICK_LIMITS) if args.quick else (CASES, LIMITS)
        rows = run(cases, limits)
    command = "python benchmarks/bench_large.py " + " ".join(argv or sys.argv[1:])
    minutes = (time.perf_counter() - began) / 60
    write_text(folder, "large.md", report(rows, command.strip(), minutes))
    write_csv(folder, "large.csv", rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
