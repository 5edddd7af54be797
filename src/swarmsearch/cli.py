"""The ``swarmsearch`` command line.

Every command goes through the same front door as the library
(:func:`swarmsearch.plan`). Errors a user can cause end in one line on stderr and
exit code 2 (1 for a failure of ours), never a traceback.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from swarmsearch import generators
from swarmsearch.argtypes import nonneg_float, positive_float, positive_int
from swarmsearch.errors import SwarmSearchError
from swarmsearch.instance import Instance
from swarmsearch.options import options_help, planner_options
from swarmsearch.plan import Plan
from swarmsearch.planners import plan as make_plan
from swarmsearch.planners import planners

logger = logging.getLogger("swarmsearch")

#: Modules that add subcommands: each has ``add_parsers(subparsers)``.
_EXTENSIONS = ("swarmsearch.experiments.cli", "swarmsearch.geocli", "swarmsearch.c2.cli")


def _check_output(path: str, suffixes: Sequence[str]) -> Path:
    out = Path(path)
    if out.suffix.lower() not in suffixes:
        raise SwarmSearchError(f"{out}: the file name must end in {' or '.join(suffixes)}")
    return out


# -- generate ---------------------------------------------------------------------------------
def _cmd_generate(args: argparse.Namespace) -> int:
    common = dict(
        n_uavs=args.uavs,
        budget_min=args.budget_min,
        budget_max=args.budget_max,
        speed=args.speed,
        rng=args.seed,
    )
    if args.kind == "grid":
        inst = generators.grid(args.rows, args.cols, args.width, args.height, **common)
    else:
        inst = generators.random(args.nodes, args.width, args.height, **common)
    inst.save(args.output)
    print(
        f"wrote {args.output}: {inst.n} nodes, {inst.n_uavs} UAVs, budgets "
        + ", ".join(f"{b / 60:.1f}" for b in inst.budgets)
        + " min"
    )
    return 0


# -- plan -------------------------------------------------------------------------------------
def format_plan_table(plan: Plan) -> str:
    """Per-UAV flight time against budget and nodes, then coverage and run time."""
    inst = plan.instance
    lines = [f"{'UAV':>4} {'flight (min)':>13} {'budget (min)':>13} {'used':>6} {'nodes':>6}"]
    for k, tour in enumerate(plan.tours):
        t, b = plan.tour_times[k], inst.budgets[k]
        used = f"{t / b:.0%}" if b > 0 else "-"
        lines.append(f"{k + 1:>4} {t / 60:>13.2f} {b / 60:>13.2f} {used:>6} {len(set(tour)):>6}")
    runtime = f"{plan.runtime * 1000:.1f} ms" if plan.runtime is not None else "n/a"
    lines.append(
        f"{plan.algorithm}: coverage {plan.coverage:.1%} ({len(plan.visited)}/{inst.n} nodes)"
        + (f", score {plan.score:g}/{inst.total_score:g}" if np.ptp(inst.scores) > 0 else "")
        + f", run time {runtime}, feasible: {'yes' if plan.is_feasible() else 'NO'}"
    )
    latency = f"{plan.latency / 60:.2f} min" if math.isfinite(plan.latency) else "-"
    lines.append(
        f"  makespan (last waypoint seen) {plan.last_sight / 60:.2f} min, latency (mean time "
        f"to first sight) {latency}, last UAV home after {plan.makespan / 60:.2f} min"
    )
    for v in plan.violations():
        lines.append(f"  violation: {v}")
    return "\n".join(lines)


def _cmd_plan(args: argparse.Namespace) -> int:
    options = planner_options(args.algorithm, args.objective, args.option)
    out = _check_output(args.output, (".json",))
    plot = _check_output(args.plot, (".png", ".svg")) if args.plot else None
    inst = Instance.load(args.instance)
    if args.time_limit is not None:
        options["time_limit"] = args.time_limit
    result = make_plan(inst, args.algorithm, rng=args.seed, reserve=args.reserve, **options)
    result.save(out)
    print(format_plan_table(result))
    print(f"wrote {out}")
    from swarmsearch.geocli import warn_crossings

    warn_crossings(result)
    if plot:
        from swarmsearch.plotting import save_plan_figure

        save_plan_figure(result, str(plot))
        print(f"wrote {plot}")
    return 0 if result.is_feasible() else 1


# -- plot -------------------------------------------------------------------------------------
def _cmd_plot(args: argparse.Namespace) -> int:
    out = _check_output(args.output, (".png", ".svg"))
    inst = Instance.load(args.instance)
    result = Plan.load(args.plan, inst)
    from swarmsearch.plotting import save_plan_figure

    save_plan_figure(result, str(out))
    print(f"wrote {out}")
    return 0


# -- demo -------------------------------------------------------------------------------------
DEMO_ALGORITHMS = ("cv-opt", "cv-ax", "gb", "dp")


def _cmd_demo(args: argparse.Namespace) -> int:
    from swarmsearch.plotting import save_plan_figure

    outdir = Path(args.output)
    outdir.mkdir(parents=True, exist_ok=True)
    # The paper's Figs. 3-5: 20 x 20 nodes 100 m apart, 4 UAVs at 10 m/s, 25 min each.
    inst = generators.grid(20, 20, 2000.0, 2000.0, n_uavs=4, budget_min=25.0, budget_max=25.0)
    inst = inst.replace(name="demo: 400-node grid, 4 UAVs, 25 min")
    inst.save(outdir / "instance.json")
    print(f"{inst.name}: {inst.n} nodes 100 m apart, v = {inst.speed:g} m/s")
    rows = []
    for name in DEMO_ALGORITHMS:
        result = make_plan(inst, name)
        result.save(outdir / f"plan-{name}.json")
        save_plan_figure(result, str(outdir / f"plan-{name}.png"))
        rows.append(result)
    print(
        f"{'algorithm':<9} {'coverage':>9} {'total flight (min)':>19} "
        f"{'run time (ms)':>14} {'feasible':>9}"
    )
    for r in rows:
        print(
            f"{r.algorithm:<9} {r.coverage:>9.1%} {r.total_time / 60:>19.1f} "
            f"{(r.runtime or 0) * 1000:>14.1f} {'yes' if r.is_feasible() else 'NO':>9}"
        )
    print(f"wrote plans and plots to {outdir}/")
    return 0


# -- warmup -----------------------------------------------------------------------------------
def _cmd_warmup(args: argparse.Namespace) -> int:
    from swarmsearch.planners.swarm import warmup

    print(f"swarm kernels ready ({warmup():.1f} s: compiled or loaded from numba's cache)")
    return 0


# -- parser -----------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="swarmsearch", description="Plan coordinated drone-swarm searches."
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    gen = sub.add_parser("generate", help="generate a paper-style instance")
    gen.add_argument("kind", choices=("grid", "random"))
    gen.add_argument("--rows", type=positive_int, default=20, help="grid rows (default 20)")
    gen.add_argument("--cols", type=positive_int, default=30, help="grid columns (default 30)")
    gen.add_argument("--width", type=positive_float, default=2000.0, help="metres (default 2000)")
    gen.add_argument("--height", type=positive_float, default=3000.0, help="metres (default 3000)")
    gen.add_argument("--nodes", type=positive_int, default=600, help="random nodes (default 600)")
    gen.add_argument("--uavs", type=positive_int, default=4, help="number of UAVs (default 4)")
    gen.add_argument("--budget-min", type=nonneg_float, default=20.0, help="minutes (default 20)")
    gen.add_argument("--budget-max", type=nonneg_float, default=30.0, help="minutes (default 30)")
    gen.add_argument("--speed", type=positive_float, default=10.0, help="m/s (default 10)")
    gen.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    gen.add_argument("-o", "--output", required=True, help="INSTANCE.json to write")
    gen.set_defaults(func=_cmd_generate)

    names = list(planners())
    pl = sub.add_parser("plan", help="plan tours for an instance")
    pl.add_argument("instance", help="INSTANCE.json, or a TOP benchmark .txt file")
    pl.add_argument(
        "--algorithm",
        "-a",
        choices=names,
        default="gb",
        metavar="NAME",
        help=f"one of: {', '.join(names)} (default gb)",
    )
    pl.add_argument("--time-limit", type=positive_float, help="seconds, for planners that take one")
    pl.add_argument(
        "--reserve",
        type=nonneg_float,
        default=0.0,
        help="fraction of each budget kept back (default 0)",
    )
    pl.add_argument(
        "--objective",
        metavar="NAME",
        help="for planners with objectives; swarm: latency (default: coverage, then mean time "
        "to first sight), coverage, total-time, makespan",
    )
    pl.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=f"a planner option, VALUE a JSON scalar (repeatable). Options: {options_help()}",
    )
    pl.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    pl.add_argument("-o", "--output", required=True, help="PLAN.json to write")
    pl.add_argument("--plot", help="also draw the plan to PLAN.png or .svg")
    pl.set_defaults(func=_cmd_plan)

    pt = sub.add_parser("plot", help="draw a plan")
    pt.add_argument("instance", help="INSTANCE.json (or TOP .txt)")
    pt.add_argument("plan", help="PLAN.json")
    pt.add_argument("-o", "--output", required=True, help="FILE.png or FILE.svg")
    pt.set_defaults(func=_cmd_plot)

    warm = sub.add_parser("warmup", help="compile the swarm planner's kernels ahead of use")
    warm.set_defaults(func=_cmd_warmup)

    demo = sub.add_parser("demo", help="the paper's Fig. 3-5 setup with all four heuristics")
    demo.add_argument("-o", "--output", default="demo-output", help="folder (default demo-output)")
    demo.set_defaults(func=_cmd_demo)

    for module in _EXTENSIONS:
        add: Callable[[argparse._SubParsersAction], None] = __import__(
            module, fromlist=["add_parsers"]
        ).add_parsers
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``swarmsearch`` console script."""
    os.environ.setdefault("MPLBACKEND", "Agg")
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="swarmsearch: %(levelname)s: %(message)s",
    )
    try:
        return int(args.func(args))
    except SwarmSearchError as err:
        print(f"swarmsearch: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("swarmsearch: interrupted", file=sys.stderr)
        return 130
    except OSError as err:
        print(f"swarmsearch: error: {err}", file=sys.stderr)
        return 1
    except MemoryError:
        print("swarmsearch: error: out of memory", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
