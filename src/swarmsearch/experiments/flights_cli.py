"""The ``swarmsearch experiment flights`` command (light: the work is in
:mod:`swarmsearch.experiments.flights`, imported when the command runs)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from swarmsearch.argtypes import nonneg_float, nonneg_int, positive_float, positive_int
from swarmsearch.errors import SwarmSearchError, UnsupportedError

if TYPE_CHECKING:
    from swarmsearch.instance import Instance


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
        "--variability",
        type=nonneg_float,
        default=None,
        help="battery bias half-width (sim only, default 0.1)",
    )
    p.add_argument(
        "--gust", type=nonneg_float, default=None, help="gusts, m/s std (sim only, default 0)"
    )
    p.add_argument(
        "--reserve", type=nonneg_float, default=0.15, help="share of budgets kept back (0.15)"
    )
    p.add_argument(
        "--fleet",
        choices=("sim", "mavlink"),
        default="sim",
        help="sim (default) or mavlink: the vehicles given by --connect",
    )
    p.add_argument(
        "--connect",
        action="append",
        metavar="URL",
        help="MAVSDK connection URL of a vehicle (--fleet mavlink), once per UAV in UAV "
        "order, e.g. --connect udpin://0.0.0.0:14541 --connect udpin://0.0.0.0:14542",
    )
    p.add_argument("-o", "--output", required=True, metavar="OUTDIR", help="folder to write")
    p.set_defaults(func=_cmd_flights)


def _cmd_flights(args: argparse.Namespace) -> int:
    vehicles = args.fleet == "mavlink"
    if args.connect and not vehicles:
        raise SwarmSearchError("--connect needs --fleet mavlink")
    if vehicles and not args.connect:
        raise SwarmSearchError("--fleet mavlink needs one --connect URL per UAV")
    if vehicles and (args.variability is not None or args.gust is not None):
        raise SwarmSearchError(
            "--variability and --gust shape the simulator (--fleet sim): real vehicles "
            "bring their own"
        )
    variability = 0.1 if args.variability is None else args.variability
    gust = 0.0 if args.gust is None else args.gust
    if not (math.isfinite(args.dt) and args.dt <= 60):
        raise SwarmSearchError(f"--dt {args.dt}: must be a number of seconds in (0, 60]")
    if not 0 <= variability < 1 or not math.isfinite(gust):
        raise SwarmSearchError("--variability must be in [0, 1) and --gust finite")
    if not 0 <= args.reserve < 1:
        raise SwarmSearchError(f"--reserve {args.reserve}: must be in [0, 1)")
    output = Path(args.output)
    if output.exists() and not output.is_dir():
        raise SwarmSearchError(f"-o {output}: is a file, not a folder")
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
    if vehicles:
        _check_vehicles(inst, args.connect, args.instance)

    def progress(text: str) -> None:
        print(f"flights: {text}", file=sys.stderr, flush=True)

    flights = run_flights(
        inst,
        args.planners,
        args.repetitions,
        seed=args.seed,
        dt=args.dt,
        variability=variability,
        gust=gust,
        reserve=args.reserve,
        connections=args.connect if vehicles else None,
        progress=progress,
    )
    argv = (
        f"--planners {','.join(args.planners)} --repetitions {args.repetitions} "
        f"--seed {args.seed} --reserve {args.reserve:g}"
        + (
            " --fleet mavlink" + "".join(f" --connect {u}" for u in args.connect)
            if vehicles
            else f" --variability {variability:g}" + (f" --gust {gust:g}" if gust else "")
        )
        + (f" --instance {args.instance}" if args.instance else "")
    )
    fleet = f"MAVLink vehicles ({', '.join(args.connect)})" if vehicles else None
    paths = write_flights(output, inst, flights, argv, fleet=fleet)
    for row in summary_rows(flights):
        print(
            f"{row['planner']}: {row['waypoints_flown_mean']:.1f}/{row['waypoints_planned']} "
            f"waypoints flown, {_seconds(row['time_flown_mean_s'])} s (planned "
            f"{row['time_planned_s']:.1f} s), battery {row['battery_flown_max_mean']:.0%} "
            f"(planned {row['battery_planned_max']:.0%}), ran out: {row['depleted']}"
        )
    print(f"wrote {', '.join(p.name for p in paths)} to {args.output}/")
    return 0


def _check_vehicles(inst: Instance, urls: list[str], path: str | None) -> None:
    """Refuse, before anything flies, what a MAVLink fleet would refuse."""
    if inst.frame is None:
        where = f"--instance {path}" if path else "the default flight test"
        raise UnsupportedError(
            f"--fleet mavlink: {where} has no geographic frame; give --instance made from "
            "a search area (`swarmsearch area`)"
        )
    if len(urls) != inst.n_uavs:
        raise SwarmSearchError(
            f"--fleet mavlink: {len(urls)} --connect URL(s) for {inst.n_uavs} UAVs "
            "(one per UAV, in UAV order)"
        )
    if len(set(urls)) != len(urls):
        raise SwarmSearchError("--fleet mavlink: every UAV needs its own --connect URL")


def _description() -> str:
    return (
        "Plans of each planner (default GB and DP) for an instance (default: 2 UAVs over a "
        "100 m x 100 m square of 50 nodes, the paper's flight test) are flown on a fleet "
        "backend, --repetitions times each, and plotted as the paper's Fig. 9a/9b: the C2 "
        "simulator (--fleet sim) or real vehicles (--fleet mavlink, one --connect URL per "
        "UAV, an instance with a geographic frame; each plan flown by the mission engine "
        "in real time, every vehicle back on the ground between flights, progress on "
        "stderr)."
    )
