"""The ``swarmsearch experiment flights`` command (light: the work is in
:mod:`swarmsearch.experiments.flights`, imported when the command runs)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from swarmsearch.argtypes import nonneg_float, nonneg_int, positive_float, positive_int
from swarmsearch.errors import SwarmSearchError, UnsupportedError


def _names(text: str) -> list[str]:
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise argparse.ArgumentTypeError("give at least one planner, e.g. gb,dp")
    return names


def add_parser(group: argparse._SubParsersAction) -> None:
    """Add the ``flights`` subcommand to the ``experiment`` group."""
    p = group.add_parser(
        "flights",
        help="the paper's flight test (Fig. 9): fly GB and DP plans on a fleet",
        description=_description(),
    )
    p.add_argument("--instance", metavar="INSTANCE.json", help="default: the flight test")
    p.add_argument(
        "--planners", type=_names, default=["gb", "dp"], metavar="A,B,...", help="default gb,dp"
    )
    p.add_argument("--repetitions", type=positive_int, default=5, help="flights per plan (5)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="root seed (default 0)")
    p.add_argument("--dt", type=positive_float, default=0.5, help="sampling step, s (0.5)")
    p.add_argument(
        "--variability", type=nonneg_float, default=0.1, help="battery bias half-width (0.1)"
    )
    p.add_argument("--gust", type=nonneg_float, default=0.0, help="gusts, m/s std (default 0)")
    p.add_argument(
        "--reserve", type=nonneg_float, default=0.15, help="share of budgets kept back (0.15)"
    )
    p.add_argument(
        "--fleet",
        choices=("sim", "mavlink"),
        default="sim",
        help="sim (default) or mavlink vehicles given by --connections",
    )
    p.add_argument("--connections", metavar="URL,...", help="MAVLink URLs, one per UAV")
    p.add_argument("-o", "--output", required=True, metavar="OUTDIR", help="folder to write")
    p.set_defaults(func=_cmd_flights)


def _cmd_flights(args: argparse.Namespace) -> int:
    if args.fleet == "mavlink":
        raise UnsupportedError(
            "experiment flights: MAVLink vehicles are not supported yet (only --fleet sim); "
            "fly the plans with `swarmsearch serve` and a mavlink fleet meanwhile"
        )
    if args.connections:
        raise SwarmSearchError("--connections needs --fleet mavlink")
    if not (math.isfinite(args.dt) and args.dt <= 60):
        raise SwarmSearchError(f"--dt {args.dt}: must be a number of seconds in (0, 60]")
    if not 0 <= args.variability < 1 or not math.isfinite(args.gust):
        raise SwarmSearchError("--variability must be in [0, 1) and --gust finite")
    if not 0 <= args.reserve < 1:
        raise SwarmSearchError(f"--reserve {args.reserve}: must be in [0, 1)")
    import swarmsearch
    from swarmsearch.experiments.flights import (
        _seconds,
        default_instance,
        run_flights,
        summary_rows,
        write_flights,
    )
    from swarmsearch.instance import Instance

    known = swarmsearch.available_planners()
    for name in args.planners:
        if name not in known:
            raise SwarmSearchError(f"unknown planner {name!r} (choose from: {', '.join(known)})")
    inst = Instance.load(args.instance) if args.instance else default_instance(args.seed)
    flights = run_flights(
        inst,
        args.planners,
        args.repetitions,
        seed=args.seed,
        dt=args.dt,
        variability=args.variability,
        gust=args.gust,
        reserve=args.reserve,
    )
    argv = (
        f"--planners {','.join(args.planners)} --repetitions {args.repetitions} "
        f"--seed {args.seed} --reserve {args.reserve:g} --variability {args.variability:g}"
        + (f" --gust {args.gust:g}" if args.gust else "")
        + (f" --instance {args.instance}" if args.instance else "")
    )
    paths = write_flights(Path(args.output), inst, flights, argv)
    for row in summary_rows(flights):
        print(
            f"{row['planner']}: {row['waypoints_flown_mean']:.1f}/{row['waypoints_planned']} "
            f"waypoints flown, {_seconds(row['time_flown_mean_s'])} s (planned "
            f"{row['time_planned_s']:.1f} s), battery {row['battery_flown_max_mean']:.0%} "
            f"(planned {row['battery_planned_max']:.0%}), ran out: {row['depleted']}"
        )
    print(f"wrote {', '.join(p.name for p in paths)} to {args.output}/")
    return 0


def _description() -> str:
    return (
        "Plans of each planner (default GB and DP) for an instance (default: 2 UAVs over a "
        "100 m x 100 m square of 50 nodes, the paper's flight test) are flown on a fleet "
        "backend, --repetitions times each, and plotted as the paper's Fig. 9a/9b."
    )
