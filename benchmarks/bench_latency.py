"""Benchmark of swarm's latency objective against PyVRP, OR-Tools and its other objectives.

Latency is the score-weighted mean time until a waypoint is first seen
(:attr:`~swarmsearch.plan.Plan.latency`): with scores as the probability that the person
is at a node, the expected time to find them, given that they are on the plan. The
baselines (``pyvrp``, ``ortools``) collect prizes and then minimise total flight time,
swarm's other objectives maximise coverage (``coverage``) or cover everything and minimise
the total (``total-time``) or the longest (``makespan``) tour time. ``latency`` is swarm's
default objective (``plan(instance, "swarm")`` is the ``latency`` row).

Instances (100-600 nodes, 2-5 UAVs): uniform random and grid fields from
:mod:`swarmsearch.generators`, Gaussian clusters, an S-shaped corridor and a field with
holes from ``bench_hard``; scores uniform or varied (a probability map: a few Gaussian
hot spots over a low floor, summing to 1). Budgets are a multiple of the nearest-neighbour
tour through every node: *loose* ones (every planner can cover everything, so latency is
what differs) either let one UAV alone fly everything (``1.05 x tour`` each) or make
every UAV fly (``1.3 x tour / UAVs`` each); *tight* ones (``0.5 x tour / UAVs``) leave
nodes out. One loose instance has wind, take-off and waypoint overheads.

On every instance every planner runs once, one after the other, in an order rotated per
instance (so no planner always runs first or last on the loaded machine); swarm's
objectives and the baselines at ``--limit`` seconds (default 5), the baselines also at
``--long`` times that on the instances marked for it. Each plan is checked by its own
:meth:`~swarmsearch.plan.Plan.violations` and by the tests' independent re-statement of
the rules (``tests/reference.py``), and the table marks an infeasible plan. The load
average is recorded at the start and after every instance (2 shared cores).

Writes ``latency.md``, ``latency.csv`` and ``latency-tours.json`` (every plan's tours, so
its figures can be recomputed) into a new temporary folder or ``--out DIR``; ``--write``
replaces the committed ones (a full run only)::

    python benchmarks/bench_latency.py --quick --out /tmp/lat
    python benchmarks/bench_latency.py --write
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import math
import os
import sys
import time
from pathlib import Path
from statistics import geometric_mean
from typing import Any

import numpy as np

from _results import add_options, add_selection_options, output_dir, selected, write_csv, write_text
from bench_clustered import nn_tour_length
from bench_hard import corridor_field, gaussian_field, holes_field
from swarmsearch import generators
from swarmsearch.atomic import write_text_atomic
from swarmsearch.errors import SwarmSearchError
from swarmsearch.instance import Instance
from swarmsearch.plan import Plan
from swarmsearch.planners import plan
from swarmsearch.planners.swarm import warmup

# The tests' plain re-statement of the rules, written independently of Plan and the planners.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from reference import independent_violations

#: Airspeed of the benchmark UAVs (m/s).
SPEED = 10.0
#: Budget per UAV, in nearest-neighbour tours through every node: each UAV could fly
#: everything alone, the UAVs together comfortably (divided by the UAVs), tight (ditto).
BUDGETS = {"alone": 1.05, "shared": 1.3, "tight": 0.5}


@dataclasses.dataclass(frozen=True)
class Spec:
    """One benchmark instance."""

    name: str
    layout: str  # random, grid, gauss, corridor, holes
    nodes: int
    uavs: int
    budget: str  # a key of BUDGETS
    scores: str  # uniform or varied
    seed: int
    flight_model: bool = False  # wind 3 m/s, take-off 20 s, 2 s per waypoint
    long: bool = False  # the baselines also run at --long times the limit

    @property
    def loose(self) -> bool:
        return self.budget != "tight"


INSTANCES = [
    Spec("random-150-3", "random", 150, 3, "alone", "uniform", 1, long=True),
    Spec("grid-144-4", "grid", 144, 4, "shared", "varied", 2),
    Spec("gauss-300-3", "gauss", 300, 3, "shared", "varied", 3),
    Spec("corridor-400-4", "corridor", 400, 4, "alone", "uniform", 4),
    Spec("holes-500-5", "holes", 500, 5, "shared", "varied", 5, flight_model=True),
    Spec("random-600-4", "random", 600, 4, "shared", "varied", 6, long=True),
    Spec("gauss-400-3-tight", "gauss", 400, 3, "tight", "uniform", 7),
    Spec("random-300-2-tight", "random", 300, 2, "tight", "varied", 8),
]
QUICK = [
    Spec("random-100-2", "random", 100, 2, "alone", "uniform", 11),
    Spec("grid-100-3", "grid", 100, 3, "shared", "varied", 12, flight_model=True),
]
QUICK_LIMIT = 1.0
#: swarm's objectives, in the table's order (``latency`` is the default).
OBJECTIVES = ("latency", "coverage", "total-time", "makespan")
BASELINES = ("pyvrp", "ortools")
#: Default time limit (s) and the baselines' longer one (times the limit).
LIMIT, LONG = 5.0, 3.0
#: A latency ratio above this counts as swarm doing worse (below it, a tie at best).
WORSE = 1.001


def probability_map(xy: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Per-node probabilities (sum 1): 2-4 Gaussian hot spots over a floor of 5 %."""
    span = np.ptp(xy, axis=0).max()
    spots = xy[rng.choice(len(xy), size=int(rng.integers(2, 5)), replace=False)]
    weight = rng.uniform(0.5, 1.0, size=len(spots))
    radius = rng.uniform(0.05, 0.2, size=len(spots)) * span
    d2 = ((xy[:, None, :] - spots[None]) ** 2).sum(-1)
    density = 0.05 + (weight * np.exp(-d2 / (2 * radius**2))).sum(1)
    return density / density.sum()


def field(spec: Spec, rng: np.random.Generator) -> np.ndarray:
    """The nodes' coordinates, the source first."""
    if spec.layout == "random":
        return np.asarray(generators.random(spec.nodes, rng=rng).coords)
    if spec.layout == "grid":
        side = math.isqrt(spec.nodes)
        return np.asarray(
            generators.grid(side, spec.nodes // side, 100.0 * side, 100.0 * side).coords
        )
    if spec.layout == "gauss":
        pts = gaussian_field(spec.nodes - 1, rng)
    elif spec.layout == "corridor":
        pts = corridor_field(spec.nodes - 1, rng, "S")
    else:
        pts = holes_field(spec.nodes - 1, rng)
    return np.vstack([pts.min(axis=0) - 100.0, pts])


def make_instance(spec: Spec) -> Instance:
    """The benchmark instance ``spec``: the source is node 0, its score 0."""
    rng = np.random.default_rng(spec.seed)
    xy = field(spec, rng)
    scores = probability_map(xy[1:], rng) if spec.scores == "varied" else np.ones(len(xy) - 1)
    scores = np.concatenate([[0.0], scores / scores.sum()])
    flight: dict[str, Any] = {}
    if spec.flight_model:
        flight = {"wind": (3.0, -1.5), "takeoff_time": 20.0, "landing_time": 20.0}
        flight["waypoint_time"] = 2.0
    inst = Instance(xy, source=0, speed=SPEED, budgets=[1.0] * spec.uavs, scores=scores, **flight)
    # the nearest-neighbour tour's length at airspeed, plus the overheads it would pay
    full = nn_tour_length(xy, 0) / SPEED + inst.waypoint_time * (len(xy) - 1)
    per_uav = BUDGETS[spec.budget] * full / (1 if spec.budget == "alone" else spec.uavs)
    if spec.flight_model:
        per_uav *= 1.15  # headwind legs and take-off / landing
    return inst.replace(budgets=[per_uav] * spec.uavs, name=spec.name)


def runs(limit: float, long: float, spec: Spec, index: int) -> list[tuple[str, str, float]]:
    """(key, planner, limit) of every run on ``spec``, rotated by ``index``."""
    out = [(f"swarm-{o}@{limit:g}", "swarm", limit) for o in OBJECTIVES]
    out += [(f"{b}@{limit:g}", b, limit) for b in BASELINES]
    if spec.long and long > 1:
        out += [(f"{b}@{long * limit:g}", b, long * limit) for b in BASELINES]
    shift = index % len(out)
    return out[shift:] + out[:shift]


def missing_baselines() -> list[str]:
    """The baselines whose package is not installed."""
    return [b for b in BASELINES if importlib.util.find_spec(b) is None]


def figures(spec: Spec, inst: Instance, key: str, p: Plan) -> dict:
    """One row of the table for plan ``p``; numbers checked finite."""
    bad = p.violations() + [
        f"independent check: {v}" for v in independent_violations(inst, p.tours)
    ]
    row: dict = {
        "instance": spec.name,
        "run": key,
        "feasible": not bad,
        "problem": bad[0] if bad else "",
        "score_fraction": p.score / inst.total_score,
        "nodes_visited": len(p.visited) - 1,
        "latency_s": p.latency,
        "last_seen_s": p.last_sight,
        "total_s": p.total_time,
        "makespan_s": p.makespan,
        "idle_uavs": sum(not inst.flies(t) for t in p.tours),
        "runtime_s": round(p.runtime or 0.0, 3),
        "note": "fallback: full coverage impossible" if p.info.get("fallback") else "",
    }
    for name in ("score_fraction", "last_seen_s", "total_s", "makespan_s", "runtime_s"):
        if not math.isfinite(row[name]) or row[name] < 0:
            raise SwarmSearchError(f"{spec.name} {key}: {name} is {row[name]}")
    if not math.isfinite(row["latency_s"]):  # nothing visited
        row["latency_s"] = ""
    return row


def run(specs: list[Spec], limit: float, long: float) -> tuple[dict, list[dict], dict]:
    """Plan every instance with every planner; (load at start, rows, tours per instance)."""
    warmup()
    load = os.getloadavg()
    print(f"load average at start: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}", flush=True)
    missing = missing_baselines()
    rows: list[dict] = []
    tours: dict = {}
    for index, spec in enumerate(specs):
        inst = make_instance(spec)
        tours[spec.name] = {"digest": inst.digest, "plans": {}}
        for key, method, seconds in runs(limit, long, spec, index):
            if method in missing:
                print(f"{spec.name} {key}: {method} is not installed, skipped", flush=True)
                continue
            options: dict = {}
            if method == "swarm":
                options["objective"] = key.split("@")[0].removeprefix("swarm-")
                if options["objective"] in ("total-time", "makespan"):
                    options["fallback"] = True  # tight budgets: the coverage plan, marked
            p = plan(inst, method, rng=0, time_limit=seconds, **options)
            row = figures(spec, inst, key, p)
            row["load"] = round(os.getloadavg()[0], 2)
            rows.append(row)
            tours[spec.name]["plans"][key] = [list(t) for t in p.tours]
            print(
                f"{spec.name} {key}: score {row['score_fraction']:.4f} latency "
                f"{p.latency / 60:.2f} min feasible {row['feasible']} load {row['load']}",
                flush=True,
            )
    return {"1": load[0], "5": load[1], "15": load[2]}, rows, tours


def ratios(rows: list[dict], limit: float) -> list[dict]:
    """swarm's latency over each baseline's, per objective, where both cover the same share.

    Only feasible plans count; the share is equal when the score fractions differ by at
    most 1e-9.
    """
    by = {(r["instance"], r["run"]): r for r in rows}
    instances = list(dict.fromkeys(r["instance"] for r in rows))
    baselines = list(dict.fromkeys(r["run"] for r in rows if not r["run"].startswith("swarm")))
    out = []
    for objective in OBJECTIVES:
        mine = f"swarm-{objective}@{limit:g}"
        for base in baselines:
            values, worse, unequal = [], [], 0
            for name in instances:
                a, b = by.get((name, mine)), by.get((name, base))
                if not (a and b and a["feasible"] and b["feasible"]):
                    continue
                if abs(a["score_fraction"] - b["score_fraction"]) > 1e-9:
                    unequal += 1
                    continue
                values.append(a["latency_s"] / b["latency_s"])
                if values[-1] > WORSE:
                    worse.append(name)
            out.append(
                {
                    "objective": objective,
                    "baseline": base,
                    "instances": len(values),
                    "unequal": unequal,
                    "geomean": geometric_mean(values) if values else math.nan,
                    "min": min(values, default=math.nan),
                    "max": max(values, default=math.nan),
                    "worse": worse,
                }
            )
    return out


def table(specs: list[Spec], load: dict, rows: list[dict], limit: float, wall: float) -> str:
    lines = [
        "# Latency: swarm's objectives against PyVRP and OR-Tools (issue 14)",
        "",
        f"load average at start: {load['1']:.2f} / {load['5']:.2f} / {load['15']:.2f} "
        "(1 / 5 / 15 min; 2 shared cores)",
        "",
        "Seed 0, one call per planner and instance, the runs of an instance one after the "
        "other in the order listed (rotated per instance). coverage = share of the score "
        "visited (scores sum to 1); latency = score-weighted mean time to first sight over "
        "the visited waypoints; last seen = when the last waypoint is first reached; total = "
        "sum of the tour times; idle = UAVs that never take off. Feasible = no violation "
        "by the plan's own check nor by `tests/reference.py`'s independent one. "
        "load = 1-minute load average after the run. Times in minutes.",
    ]
    for spec in specs:
        mine = [r for r in rows if r["instance"] == spec.name]
        if not mine:
            continue
        extra = ", wind 3.4 m/s, take-off/landing 20 s, 2 s per waypoint" * spec.flight_model
        lines += [
            "",
            f"## {spec.name}: {spec.nodes} nodes, {spec.uavs} UAVs, {spec.budget} budget "
            f"({'loose' if spec.loose else 'tight'}), {spec.scores} scores{extra}",
            "",
            "| run | feasible | coverage | latency | last seen | total | idle | load | note |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for r in mine:
            lat = f"{r['latency_s'] / 60:.2f}" if r["latency_s"] != "" else "–"
            ok = "yes" if r["feasible"] else f"**NO**: {r['problem']}"
            lines.append(
                f"| {r['run']} | {ok} | {100 * r['score_fraction']:.2f} % | {lat} | "
                f"{r['last_seen_s'] / 60:.2f} | {r['total_s'] / 60:.2f} | {r['idle_uavs']} | "
                f"{r['load']} | {r['note']} |"
            )
    lines += [
        "",
        "## Summary: swarm's latency / the baseline's",
        "",
        "On the instances where both plans are feasible and cover the same share of the score "
        "(unequal = instances left out because the coverage differs); < 1: swarm finds "
        "the person sooner.",
        "",
        "| swarm objective | baseline | instances | unequal | geometric mean | min | max "
        f"| instances where swarm is worse (ratio > {WORSE:g}) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for q in ratios(rows, limit):
        nums = " | ".join(
            f"{q[k]:.3f}" if math.isfinite(q[k]) else "–" for k in ("geomean", "min", "max")
        )
        lines.append(
            f"| {q['objective']} | {q['baseline']} | {q['instances']} | {q['unequal']} | "
            f"{nums} | {', '.join(q['worse']) or 'none'} |"
        )
    end = os.getloadavg()
    lines += [
        "",
        f"load average at end: {end[0]:.2f} / {end[1]:.2f} / {end[2]:.2f}; the run took "
        f"{wall:.0f} s of wall time.",
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_selection_options(parser, f"2 small instances at {QUICK_LIMIT:g} s")
    parser.add_argument(
        "--limit", type=float, default=None, help=f"seconds per plan (default {LIMIT:g})"
    )
    parser.add_argument(
        "--long",
        type=float,
        default=LONG,
        help=f"the baselines' longer limit, times --limit (default {LONG:g}; 1 = none)",
    )
    add_options(parser)
    args = parser.parse_args()
    for name in ("limit", "long"):
        value = getattr(args, name)
        if value is not None and not (math.isfinite(value) and 0 < value <= 600):
            parser.error(f"--{name}: must be a number in (0, 600], got {value}")
    if args.long < 1:
        parser.error(f"--long: must be at least 1, got {args.long}")
    pool = QUICK if args.quick else INSTANCES  # --only picks among --quick's with it
    names = selected(parser, args, [s.name for s in pool], [s.name for s in pool])
    specs = [s for s in pool if s.name in names]
    limit = args.limit if args.limit is not None else (QUICK_LIMIT if args.quick else LIMIT)
    skipped = [
        flag
        for flag, on in (
            ("--quick", args.quick),
            ("--only", bool(args.only)),
            ("--limit", args.limit is not None and args.limit != LIMIT),
            ("--long", args.long != LONG),
        )
        if on
    ]
    if args.write and missing_baselines():
        skipped.append(f"a missing baseline ({', '.join(missing_baselines())})")
    out = output_dir(parser, args, skipped)
    began = time.perf_counter()
    load, rows, tours = run(specs, limit, args.long)
    wall = time.perf_counter() - began
    if not rows:
        parser.error("no plan was made (no instance selected?)")
    write_csv(out, "latency.csv", rows)
    path = out / "latency-tours.json"
    write_text_atomic(path, json.dumps({"limit": limit, "instances": tours}) + "\n")
    print(f"wrote {path}")
    write_text(out, "latency.md", table(specs, load, rows, limit, wall))


if __name__ == "__main__":
    main()
