"""``swarmsearch experiment paper`` and ``swarmsearch experiment run CONFIG.toml``.

``paper`` reproduces the paper's evaluation (Figs. 6 and 7); ``run`` runs the same
machinery on the user's own scenarios described in a TOML file (see
``examples/experiment.toml``). Both write into an output folder that a second run
resumes; see ``docs/experiments.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from swarmsearch.argtypes import nonneg_int, positive_float, positive_int

if TYPE_CHECKING:
    import pandas as pd

    from swarmsearch.experiments.scenario import Experiment

# The experiment machinery (numpy, pandas, Dask) is imported inside the commands: this
# module's parser is built at every start of the command line.


def _names(text: str) -> list[str]:
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise argparse.ArgumentTypeError("give at least one algorithm, e.g. gb,dp")
    return names


def _add_execution(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="OUTDIR",
        help="folder for the results; running again resumes it",
    )
    p.add_argument(
        "--workers",
        type=positive_int,
        metavar="N",
        help="local worker processes (default: the number of cores)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on an existing Dask cluster, e.g. tcp://host:8786",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--no-plots",
        action="store_true",
        help="tables and report only: no figures or tour plots (much faster on small runs)",
    )


def add_parser(group: argparse._SubParsersAction) -> None:
    """Add the ``paper`` and ``run`` subcommands to the ``experiment`` group."""
    paper = group.add_parser(
        "paper",
        help="the paper's Monte Carlo evaluation (Figs. 6, 7) and a report",
        description="Two networks (20 x 30 grid, 600 random nodes over 2000 m x 3000 m), "
        "4/5/6 UAVs at 10 m/s, budgets U[20, 30] min, RUNS draws each.",
    )
    paper.add_argument(
        "--runs",
        type=positive_int,
        default=100,
        help="Monte Carlo draws per network and fleet size (default 100)",
    )
    paper.add_argument("--seed", type=nonneg_int, default=0, help="root seed (default 0)")
    paper.add_argument(
        "--algorithms",
        type=_names,
        metavar="A,B,...",
        help="registered planners (default: cv-opt,cv-ax,gb,dp and swarm if registered)",
    )
    paper.add_argument(
        "--time-limit",
        type=positive_float,
        metavar="SECONDS",
        help="for the planners that take a time limit",
    )
    _add_execution(paper)
    paper.set_defaults(func=_cmd_paper)

    run = group.add_parser(
        "run",
        help="run your own scenarios from a TOML file (see examples/experiment.toml)",
    )
    run.add_argument("config", metavar="CONFIG.toml", help="experiment description")
    _add_execution(run)
    run.set_defaults(func=_cmd_run)


def _cmd_paper(args: argparse.Namespace) -> int:
    from swarmsearch.experiments.scenario import paper_experiment

    exp = paper_experiment(
        runs=args.runs, seed=args.seed, algorithms=args.algorithms, time_limit=args.time_limit
    )
    return _execute(exp, args)


def _cmd_run(args: argparse.Namespace) -> int:
    from swarmsearch.experiments.scenario import load_experiment

    return _execute(load_experiment(args.config), args)


def _execute(exp: Experiment, args: argparse.Namespace) -> int:
    from swarmsearch.experiments.report import write_outputs
    from swarmsearch.experiments.runner import RAW, Interrupted, run_experiment
    from swarmsearch.experiments.scenario import is_paper_setup

    outdir = Path(args.output)
    print(
        f"{exp.name}: {len(exp.networks)} networks x {len(exp.fleets)} fleet sizes x "
        f"{exp.runs} draws x {len(exp.algorithms)} algorithms = {exp.n_plans} plans -> {outdir}/"
    )
    try:
        made = run_experiment(
            exp,
            outdir,
            workers=args.workers,
            scheduler=args.scheduler,
            progress=False if args.no_progress else None,
        )
    except Interrupted as stop:  # the CLI prints it as its one line, exit code 130
        raise KeyboardInterrupt(
            f"{stop.done} of {stop.total} plans are kept in {outdir / RAW}; "
            "run the same command again to resume"
        ) from None
    if made < exp.n_plans:
        print(f"resumed: {exp.n_plans - made} plans were already done, {made} new")
    out = write_outputs(outdir, exp, plots=not args.no_plots)
    if is_paper_setup(exp):
        _print_comparison(out["summary"])
    bad = int((~out["raw"]["feasible"]).sum())
    if bad:
        print(f"warning: {bad} plans are infeasible (see the feasible column of {RAW})")
    print(
        f"wrote {outdir / RAW}, summary.csv, {len(out['figures'])} figures, "
        f"{len(out['tours'])} tour plots and {out['report']}"
    )
    return 0


def _print_comparison(summary: pd.DataFrame) -> None:
    from swarmsearch.experiments.report import PAPER_COVERAGE, PAPER_FLEET, paper_comparison

    rows = paper_comparison(summary)
    if not rows:
        return
    print(f"mean coverage with {PAPER_FLEET} UAVs (ours vs paper):")
    for net in PAPER_COVERAGE:
        cells = [
            f"{r['algorithm']} {r['ours']:.1%} vs {r['paper']:.0%}"
            for r in rows
            if r["network"] == net
        ]
        if cells:
            print(f"  {net:<7} " + ", ".join(cells))
