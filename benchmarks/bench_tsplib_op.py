"""Benchmark of ``swarm`` on the large TSPLIB orienteering instances against PyVRP (issue 19).

The instances are the Orienteering Problem (OP) benchmark of Fischetti, Salazar-González
& Toth (1998, "Solving the orienteering problem through branch-and-cut", INFORMS J. on
Computing 10) extended to large TSPLIB files by Kobeaga, Merino & Lozano (2018, "An
efficient evolutionary algorithm for the orienteering problem", Computers & OR 90; the
instances and their EA4OP solutions are published as OPLib). Built from a TSPLIB
``.tsp`` file (``EUC_2D``) exactly as there:

- the depot is node 1 (index 0 here: the source, where the single UAV's tour ends);
- scores, node ``i`` counted from 1: gen1 ``1``; gen2 ``1 + (7141 (i - 1) + 73) mod 100``
  (the depot included); gen3 ``1 + floor(99 d(1, i) / max_j d(1, j))`` with ``d`` the
  TSPLIB distance, and 0 at the depot;
- budget (``COST_LIMIT``) ``ceil(0.5 * v(TSP))``, ``v(TSP)`` the optimal tour length
  (:data:`TSP_OPTIMUM`, from TSPLIB).

The TSPLIB distance is ``nint(sqrt(dx^2 + dy^2))``; an :class:`Instance` costs the
continuous Euclidean distance over the airspeed. Here the coordinates are metres and the
speed is 1 m/s, so a tour's time in seconds is its continuous length, and the budget is
``COST_LIMIT`` seconds. Continuous lengths are longer or shorter than the TSPLIB ones
(each arc by < 0.5); on the drilling boards (``fl*``), where many holes are less than a
unit apart, much longer: EA4OP's best fl1400-gen2 tour is 10,064 in TSPLIB distances but
10,192.6 continuous, over the budget. So the best-known scores (:data:`BEST_KNOWN`,
EA4OP's solutions in OPLib) are for a looser problem on some fields; every plan's TSPLIB
length is reported next to its score (``nint`` column: TSPLIB length, ``*`` if over the
limit there).

For every instance: swarm at 5, 20 and 60 s (objective ``coverage``) and PyVRP at 20 s
(the registered planner), one process after the other, plus the 60 s call's best-so-far
at 1/2/5/20 s (its trace). The load average is recorded. The TSPLIB files are not in this
repository: give their folder with ``--tsplib DIR`` (files ``NAME.tsp``).

Writes ``tsplib-op.md`` and ``tsplib-op.csv`` into a new temporary folder or ``--out
DIR``; ``--write`` replaces the committed ones (a full run only)::

    python benchmarks/bench_tsplib_op.py --tsplib ~/tsplib --quick --out /tmp/op
    python benchmarks/bench_tsplib_op.py --tsplib ~/tsplib --write
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path
from typing import NoReturn

import numpy as np

from _results import (
    add_limit_options,
    add_options,
    checked_limits,
    output_dir,
    partial_flags,
    write_csv,
    write_text,
)
from swarmsearch.instance import Instance
from swarmsearch.plan import Plan
from swarmsearch.planners import plan
from swarmsearch.planners.swarm import warmup

#: Optimal TSP tour lengths (TSPLIB's published optima), for the budgets.
TSP_OPTIMUM = {
    "d493": 35002,
    "d1291": 50801,
    "d2103": 80450,
    "fl417": 11861,
    "fl1400": 20127,
    "fl1577": 22249,
    "pcb3038": 137694,
    "pr2392": 378032,
    "rat783": 8806,
    "rl1304": 252948,
    "u1817": 57201,
}
#: Best known scores: EA4OP's solutions (Kobeaga, Merino & Lozano 2018) as published in
#: OPLib (``solutions/ea4op/genG/NAME-genG-50.sol``, ``ROUTE_SCORE``), TSPLIB distances.
BEST_KNOWN = {
    ("d493", 2): 16729, ("d493", 3): 24981,
    ("d1291", 2): 35153, ("d1291", 3): 38132,
    ("d2103", 2): 57202, ("d2103", 3): 77333,
    ("fl417", 2): 11787, ("fl417", 3): 14186,
    ("fl1400", 2): 56258, ("fl1400", 3): 57226,
    ("fl1577", 2): 45505, ("fl1577", 3): 45692,
    ("pcb3038", 2): 91842, ("pcb3038", 3): 104667,
    ("pr2392", 2): 71018, ("pr2392", 3): 84094,
    ("rat783", 2): 24861, ("rat783", 3): 26797,
    ("rl1304", 2): 40561, ("rl1304", 3): 41214,
    ("u1817", 2): 50366, ("u1817", 3): 63639,
}  # fmt: skip
#: (TSPLIB name, score generation) of a full run, and of ``--quick``.
INSTANCES = [
    ("fl1400", 2),
    ("d2103", 3),
    ("d493", 2),
    ("d1291", 3),
    ("rl1304", 2),
    ("pcb3038", 3),
]
QUICK = [("fl1400", 2), ("d2103", 3)]
#: swarm time limits, and PyVRP's.
SWARM_LIMITS, PYVRP_LIMIT = (5.0, 20.0, 60.0), 20.0


def read_tsplib(path: Path) -> np.ndarray:
    """The node coordinates of a TSPLIB ``EUC_2D`` file."""
    header: dict[str, str] = {}
    coords: list[tuple[float, float]] = []
    section = False
    for line in path.read_text(encoding="ascii").splitlines():
        text = line.strip()
        if not text or text == "EOF":
            continue
        if text == "NODE_COORD_SECTION":
            section = True
        elif section:
            parts = text.split()
            coords.append((float(parts[1]), float(parts[2])))
        elif ":" in text:
            key, _, value = text.partition(":")
            header[key.strip()] = value.strip()
    if header.get("EDGE_WEIGHT_TYPE") != "EUC_2D":
        raise ValueError(f"{path}: EDGE_WEIGHT_TYPE {header.get('EDGE_WEIGHT_TYPE')}, not EUC_2D")
    if len(coords) != int(header["DIMENSION"]):
        raise ValueError(f"{path}: {len(coords)} coordinates for DIMENSION {header['DIMENSION']}")
    return np.array(coords)


def tsplib_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """TSPLIB's ``EUC_2D`` distance: the Euclidean distance rounded to the nearest integer."""
    return np.floor(np.hypot(*(np.asarray(a) - np.asarray(b)).T) + 0.5)


def op_scores(xy: np.ndarray, generation: int) -> np.ndarray:
    """Fischetti et al.'s score generations (node ``i`` counted from 1, the depot first)."""
    n = len(xy)
    if generation == 1:
        return np.ones(n)
    if generation == 2:
        return 1.0 + (7141 * np.arange(n) + 73) % 100
    d = tsplib_distance(xy, xy[0])
    scores = 1.0 + np.floor(99 * d / d.max())
    scores[0] = 0.0
    return scores


def make_instance(folder: Path, name: str, generation: int) -> tuple[Instance, int]:
    """The OP instance ``name``-gen``generation``-50 and its ``COST_LIMIT``."""
    xy = read_tsplib(folder / f"{name}.tsp")
    limit = math.ceil(0.5 * TSP_OPTIMUM[name])
    inst = Instance(
        xy,
        source=0,
        speed=1.0,
        budgets=[float(limit)],
        scores=op_scores(xy, generation),
        name=f"{name}-gen{generation}-50",
    )
    return inst, limit


def tsplib_length(p: Plan) -> int:
    """The plan's tour length in TSPLIB distances."""
    xy = p.instance.coords
    tour = np.asarray(p.tours[0])
    return int(tsplib_distance(xy[tour[1:]], xy[tour[:-1]]).sum())


def best_at(trace: list[list[float]], seconds: float) -> float:
    """Best score in a swarm trace at ``seconds`` since the call began (0 if none)."""
    score = 0.0
    for t, sc, _ in trace:
        if t <= seconds:
            score = max(score, sc)
    return score


def checked(p: Plan, what: str) -> Plan:
    """``p``, refused unless the plan's own checks pass."""
    if not p.is_feasible():
        raise AssertionError(f"{what}: infeasible plan: {p.violations()}")
    return p


def run(
    instances: list[tuple[Instance, int, int]], limits: tuple[float, ...], pyvrp_limit: float
) -> list[dict]:
    """One row per (instance, COST_LIMIT, best known score)."""
    warmup()
    rows = []
    for inst, limit, best in instances:
        row: dict = {
            "instance": inst.name,
            "nodes": inst.n,
            "limit": limit,
            "best_known": best,
        }
        p = checked(plan(inst, "pyvrp", rng=0, time_limit=pyvrp_limit), f"{inst.name} pyvrp")
        row[f"pyvrp@{pyvrp_limit:g}"] = p.score
        row[f"pyvrp@{pyvrp_limit:g}_nint"] = tsplib_length(p)
        # 0: PyVRP found no feasible plan (the idle tour scores the depot's own score)
        row[f"pyvrp@{pyvrp_limit:g}_visits"] = len(p.tours[0]) - 2
        trace: list[list[float]] = []
        for t in limits:
            p = plan(inst, "swarm", rng=0, time_limit=t, objective="coverage")
            checked(p, f"{inst.name} swarm@{t:g}")
            row[f"swarm@{t:g}"] = p.score
            row[f"swarm@{t:g}_nint"] = tsplib_length(p)
            row[f"swarm@{t:g}_s"] = round(p.runtime, 2)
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

    def cell(r: dict, h: str) -> str:
        if h == ref and not int(r[f"{ref}_visits"]):
            return "none feasible"
        over = "*" if int(r[f"{h}_nint"]) > int(r["limit"]) else ""
        ratio = f" ({r[h] / r[ref]:.3f})" if int(r[f"{ref}_visits"]) and h != ref else ""
        return f"{r[h]:.0f}{ratio} [{r[f'{h}_nint']}{over}]"

    lines = [
        "# swarm on the TSPLIB orienteering instances (issue 19)",
        "",
        "One UAV, budget = COST_LIMIT = ceil(0.5 x optimal TSP length) seconds at 1 m/s "
        "(continuous Euclidean costs); score collected (objective `coverage`), seed 0; "
        f"ratio to PyVRP at {pyvrp_limit:g} s on the same instance in the same run (none "
        "where it found no feasible plan); "
        "[TSPLIB length of the plan's tour, * if over COST_LIMIT in TSPLIB distances]; "
        "best known = EA4OP's solution in OPLib (TSPLIB distances); curve = the "
        f"best-so-far of the {max(limits):g} s call at 1 / 2 / 5 / 20 s; load = 1-minute "
        "load average at the end of the instance (2 shared cores).",
        "",
        f"| instance | nodes | limit | best known | {ref} | "
        + " | ".join(heads)
        + f" | swarm@{max(limits):g} / best | curve | load |",
        "|---" * (8 + len(heads)) + "|",
    ]
    for r in rows:
        top = r[f"swarm@{max(limits):g}"]
        share = f"{top / r['best_known']:.3f}" if r["best_known"] else "-"
        curve = " / ".join(f"{r[k]:.0f}" for k in r if str(k).startswith("curve@"))
        lines.append(
            f"| {r['instance']} | {r['nodes']} | {r['limit']} | {r['best_known'] or '-'} | "
            f"{cell(r, ref)} | "
            + " | ".join(cell(r, h) for h in heads)
            + f" | {share} | {curve} | {r['load']} |"
        )
    return "\n".join(lines) + "\n"


def parse_instance(text: str) -> tuple[str, int]:
    """``NAME-genG`` (``fl1400-gen2``) as (name, generation)."""
    name, _, gen = text.partition("-gen")
    if name not in TSP_OPTIMUM or gen not in ("1", "2", "3"):
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected NAME-genG with NAME one of {', '.join(TSP_OPTIMUM)} and G 1-3"
        )
    return name, int(gen)


def fail(message: str) -> NoReturn:
    """One line on stderr, exit 2."""
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--tsplib", type=Path, required=True, metavar="DIR", help="folder of TSPLIB .tsp files"
    )
    parser.add_argument("--quick", action="store_true", help="only fl1400-gen2 and d2103-gen3")
    parser.add_argument(
        "--only", nargs="+", type=parse_instance, metavar="NAME-genG", help="only these"
    )
    add_limit_options(parser, SWARM_LIMITS, PYVRP_LIMIT)
    add_options(parser)
    args = parser.parse_args()
    chosen = args.only or (QUICK if args.quick else INSTANCES)
    limits = checked_limits(parser, args)
    if not args.tsplib.is_dir():
        fail(f"--tsplib {args.tsplib}: no such folder (TSPLIB's .tsp files are not shipped)")
    missing = [f"{n}.tsp" for n in sorted({n for n, _ in chosen})]
    missing = [f for f in missing if not (args.tsplib / f).is_file()]
    if missing:
        fail(f"--tsplib {args.tsplib}: no {', '.join(missing)} there")
    instances = []
    for name, generation in chosen:
        try:
            inst, limit = make_instance(args.tsplib, name, generation)
        except (ValueError, KeyError, IndexError, UnicodeDecodeError) as exc:
            fail(f"{args.tsplib / (name + '.tsp')}: not a TSPLIB EUC_2D file ({exc})")
        instances.append((inst, limit, BEST_KNOWN.get((name, generation), 0)))
    skipped = partial_flags(args, SWARM_LIMITS, PYVRP_LIMIT)
    out = output_dir(parser, args, skipped)
    rows = run(instances, limits, args.pyvrp_limit)
    write_csv(out, "tsplib-op.csv", rows)
    write_text(out, "tsplib-op.md", table(rows, limits, args.pyvrp_limit))


if __name__ == "__main__":
    main()
