"""The ``swarmsearch`` command line.

Every command goes through the same front door as the library
(:func:`swarmsearch.plan`). Every error ends in exactly one line on stderr and exit
code 2 (1 for a failure of ours), never a traceback; Ctrl-C at any moment ends in one
line and exit code 130. Outputs are checked before any work and written atomically.

Start-up is kept short (``swarmsearch --help`` loads no planner, no plotting, no Dask):
heavy modules are imported inside the commands that need them. A command module adds
its parsers with ``add_parsers(subparsers)`` and may set a ``preflight(args)`` default,
run before the command (checks that must pass before anything is written).
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

from swarmsearch import __version__
from swarmsearch.argtypes import nonneg_float, positive_float, positive_int
from swarmsearch.errors import SwarmSearchError
from swarmsearch.planners.registry import planner_names

if TYPE_CHECKING:
    from swarmsearch.instance import Instance
    from swarmsearch.plan import Plan
from swarmsearch.flightcli import add_flight_options, describe, with_flight_options
from swarmsearch.options import options_help, planner_options

logger = logging.getLogger("swarmsearch")

#: Modules that add subcommands: each has ``add_parsers(subparsers)``.
_EXTENSIONS = ("swarmsearch.experiments.cli", "swarmsearch.geocli", "swarmsearch.c2.cli")

#: Lines some libraries append to their messages (SQLAlchemy's link to its docs).
_NOISE = ("(Background on this error at:",)


def one_line(message: object) -> str:
    """``message`` as one line: its lines joined, library boilerplate dropped."""
    lines = [ln.strip() for ln in str(message).splitlines()]
    kept = [ln for ln in lines if ln and not ln.startswith(_NOISE)]
    return " ".join(kept) or type(message).__name__


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser with one-line errors: ``PROG: error: MESSAGE (see PROG --help)``.

    argparse prints the whole usage before its error (3 to 7 lines); one line that
    says what is wrong and where to look is easier to read, and to test.
    """

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)\n")


def check_output(path: str, suffixes: Sequence[str], what: str = "") -> Path:
    """``path`` as an output file: its suffix one of ``suffixes``, not a folder.

    Called before any work, so a bad output name fails before anything is written.
    """
    out = Path(path)
    label = f"{what} {out}" if what else str(out)
    if out.is_dir():
        raise SwarmSearchError(f"{label}: is a folder; give a file name ending in {suffixes[0]}")
    if out.suffix.lower() not in suffixes:
        raise SwarmSearchError(f"{label}: the file name must end in {' or '.join(suffixes)}")
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise SwarmSearchError(f"{label}: {parent} is a file, not a folder")
            break
    return out


# -- generate ---------------------------------------------------------------------------------
def _cmd_generate(args: argparse.Namespace) -> int:
    from swarmsearch import generators

    out = check_output(args.output, (".json",))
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
    inst = with_flight_options(inst, args)
    inst.save(out)
    print(
        f"wrote {out}: {inst.n} nodes, {inst.n_uavs} UAVs, budgets "
        + ", ".join(f"{b / 60:.1f}" for b in inst.budgets)
        + " min"
        + (f"; {describe(inst)}" if inst.has_flight_model else "")
    )
    return 0


# -- plan -------------------------------------------------------------------------------------
def format_plan_table(plan: Plan) -> str:
    """Per-UAV flight time against budget, nodes, airspeed (and, in wind, the time the
    wind costs), then coverage and run time.

    For an exact model, one more line with its status, objective, bound and gap, saying
    plainly when optimality was not proven.
    """
    import numpy as np

    inst = plan.instance
    lines = [
        f"{'UAV':>4} {'flight (min)':>13} {'budget (min)':>13} {'used':>6} {'nodes':>6}"
        + _flight_header(inst)
    ]
    for k, tour in enumerate(plan.tours):
        t, b = plan.tour_times[k], inst.budgets[k]
        used = f"{t / b:.0%}" if b > 0 else "-"
        lines.append(
            f"{k + 1:>4} {t / 60:>13.2f} {b / 60:>13.2f} {used:>6} {len(set(tour)):>6}"
            + _flight_cells(inst, k, tour)
        )
    runtime = f"{plan.runtime * 1000:.1f} ms" if plan.runtime is not None else "n/a"
    lines.append(
        f"{plan.algorithm}: coverage {plan.coverage:.1%} ({len(plan.visited)}/{inst.n} nodes)"
        + (f", score {plan.score:g}/{inst.total_score:g}" if np.ptp(inst.scores) > 0 else "")
        + f", run time {runtime}, feasible: {'yes' if plan.is_feasible() else 'NO'}"
    )
    exact = format_exact_status(plan.info)
    if exact:
        lines.append(exact)
    if inst.has_flight_model:
        lines.append(describe(inst))
    latency = f"{plan.latency / 60:.2f} min" if math.isfinite(plan.latency) else "-"
    lines.append(
        f"  makespan (last waypoint seen) {plan.last_sight / 60:.2f} min, latency (mean time "
        f"to first sight) {latency}, last UAV home after {plan.makespan / 60:.2f} min"
    )
    for v in plan.violations():
        lines.append(f"  violation: {v}")
    return "\n".join(lines)


def _number(value: Any) -> float | None:
    import math

    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if math.isfinite(value) else None


def format_exact_status(info: Any) -> str | None:
    """The line about an exact model's solve (``None`` if ``info`` is not from one).

    ``info`` is a plan's ``info`` from :mod:`swarmsearch.milp` (``model``, ``status``,
    ``objective``, ``bound``, ``gap``). Only ``status == "optimal"`` is called optimal.
    """
    if not hasattr(info, "get") or info.get("model") not in ("p1", "p2", "p3"):
        return None
    model = str(info["model"]).upper()
    status = str(info.get("status", "unknown"))
    unit = "" if model == "P3" else " s"
    objective, bound, gap = (_number(info.get(key)) for key in ("objective", "bound", "gap"))
    parts = [
        f"{model} status: {status}",
        f"objective {objective:g}{unit}" if objective is not None else "objective unknown",
        f"bound {bound:g}{unit}" if bound is not None else "no bound",
        f"gap {gap:.1%}" if gap is not None else "gap unknown",
    ]
    if status == "optimal":
        verdict = "proven optimal (within HiGHS' gap tolerance)"
    else:
        verdict = "optimality NOT proven: a better plan may exist"
        if gap is not None:
            verdict += f" (up to {gap:.1%} away)"
    return ", ".join(parts) + f" -- {verdict}"


def load_instance(path: str, *, what: str = "instance") -> Instance:
    """An instance from INSTANCE.json, a TOP .txt file, or the one a PLAN.json embeds.

    A plan file is self-contained (it embeds the instance it was made for), so given
    where an instance is expected it stands for that instance; a note says so.
    """
    from swarmsearch.instance import Instance, read_json
    from swarmsearch.plan import Plan

    if Path(path).suffix.lower() == ".json":
        data = read_json(Path(path))
        if isinstance(data, dict) and "tours" in data:
            plan = Plan.load(path)
            print(
                f"note: {path} is a plan (by {plan.algorithm or 'an unknown planner'}), "
                f"not an instance: using the {what} it embeds"
            )
            return plan.instance
    return Instance.load(path)


def _flight_header(inst: Instance) -> str:
    return f" {'speed (m/s)':>11}" + (f" {'wind (min)':>10}" if not inst.calm else "")


def _flight_cells(inst: Instance, k: int, tour: Sequence[int]) -> str:
    """Airspeed of UAV ``k`` and, in wind, the minutes the wind adds to its legs."""
    cells = f" {inst.speeds[k]:>11.1f}"
    if not inst.calm:
        cells += f" {inst.tour_breakdown(k, tour)['wind'] / 60:>+10.2f}"
    return cells


def _cmd_plan(args: argparse.Namespace) -> int:
    from swarmsearch.planners import get_planner, plan

    options = planner_options(args.algorithm, args.objective, args.option)
    out = check_output(args.output, (".json",), "-o")
    figure = check_output(args.plot, (".png", ".svg"), "--plot") if args.plot else None
    if figure is not None and figure.resolve() == out.resolve():
        raise SwarmSearchError(f"--plot {figure}: the same file as -o")
    spec = get_planner(args.algorithm)
    if args.time_limit is not None and not spec.time_limit:
        raise SwarmSearchError(f"--time-limit: {spec.name} does not take a time limit")
    inst = load_instance(args.instance)
    if args.time_limit is not None:
        options["time_limit"] = args.time_limit
    logger.info("planning %s (%d nodes, %d UAVs)", spec.name, inst.n, inst.n_uavs)
    result = plan(inst, spec.name, rng=args.seed, reserve=args.reserve, **options)
    result.save(out)
    print(format_plan_table(result))
    print(f"wrote {out}")
    from swarmsearch.geocli import warn_crossings

    warn_crossings(result)
    if figure is not None:
        from swarmsearch.plotting import save_plan_figure

        save_plan_figure(result, str(figure))
        print(f"wrote {figure}")
    return 0 if result.is_feasible() else 1


# -- plot -------------------------------------------------------------------------------------
def _cmd_plot(args: argparse.Namespace) -> int:
    from swarmsearch.plan import Plan

    out = check_output(args.output, (".png", ".svg"), "-o")
    if len(args.files) == 1:
        result = Plan.load(args.files[0])
    elif len(args.files) == 2:
        result = Plan.load(args.files[1], load_instance(args.files[0]))
    else:
        raise SwarmSearchError("give PLAN.json, or INSTANCE PLAN.json")
    from swarmsearch.plotting import save_plan_figure

    save_plan_figure(result, str(out))
    print(f"wrote {out}")
    return 0


# -- demo -------------------------------------------------------------------------------------
DEMO_ALGORITHMS = ("cv-opt", "cv-ax", "gb", "dp")


def _cmd_demo(args: argparse.Namespace) -> int:
    from swarmsearch import generators
    from swarmsearch.planners import plan
    from swarmsearch.plotting import save_plan_figure

    outdir = Path(args.output)
    if outdir.exists() and not outdir.is_dir():
        raise SwarmSearchError(f"-o {outdir}: is a file, not a folder")
    outdir.mkdir(parents=True, exist_ok=True)
    # The paper's Figs. 3-5: 20 x 20 nodes 100 m apart, 4 UAVs at 10 m/s, 25 min each.
    inst = generators.grid(20, 20, 2000.0, 2000.0, n_uavs=4, budget_min=25.0, budget_max=25.0)
    inst = inst.replace(name="demo: 400-node grid, 4 UAVs, 25 min")
    inst.save(outdir / "instance.json")
    print(f"{inst.name}: {inst.n} nodes 100 m apart, v = {inst.speed:g} m/s")
    rows = []
    for name in DEMO_ALGORITHMS:
        result = plan(inst, name)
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


# -- serve (checks run before the C2 server touches its database) ----------------------------
#: pip names of SQLAlchemy database drivers whose import name differs.
_DRIVER_PACKAGES = {
    "psycopg": "psycopg[binary]",
    "psycopg2": "psycopg2-binary",
    "pymysql": "PyMySQL",
    "MySQLdb": "mysqlclient",
}


def check_port_free(host: str, port: int) -> None:
    """Refuse, in one line, a ``host:port`` this process cannot listen on.

    The server binds the same way (``SO_REUSEADDR``, as uvicorn does), so a port held by
    another server fails here, before the database is created or the URL printed. A
    server that grabs the port between this check and its start still fails, later.
    """
    import socket

    try:
        family, kind, proto, _, address = socket.getaddrinfo(
            host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE
        )[0]
    except socket.gaierror as err:
        raise SwarmSearchError(f"--host {host}: cannot resolve it ({err.strerror})") from None
    with socket.socket(family, kind, proto) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind(address)
        except OSError as err:
            raise SwarmSearchError(
                f"cannot listen on {host}:{port}: {err.strerror or err} "
                "(another server on that port? choose another with --port)"
            ) from None


def check_database_driver(db: str) -> None:
    """Refuse, in one line, a database URL whose driver is not installed (or not known)."""
    if "://" not in db:
        return  # a SQLite file name
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError

    try:
        url = make_url(db)
        dialect = url.get_dialect()
    except (ArgumentError, NoSuchModuleError, ValueError) as err:
        raise SwarmSearchError(
            f"--db: not a database URL SQLAlchemy knows: {one_line(err)}"
        ) from None
    shown = url.render_as_string(hide_password=True)
    try:
        dialect.import_dbapi()
    except ImportError as err:
        module = (err.name or "").split(".")[0] or url.drivername
        package = _DRIVER_PACKAGES.get(module, module)
        raise SwarmSearchError(
            f"--db {shown}: the {url.drivername} driver needs the Python package "
            f"{module!r}, which is not installed: pip install '{package}'"
        ) from None


def _preflight_serve(args: argparse.Namespace) -> None:
    check_port_free(args.host, args.port)
    check_database_driver(args.db)


# -- warmup -----------------------------------------------------------------------------------
def _cmd_warmup(args: argparse.Namespace) -> int:
    from swarmsearch import airspace
    from swarmsearch.planners.swarm import warmup

    began = time.perf_counter()
    airspace.warmup()
    routing = time.perf_counter() - began
    print(
        f"swarm kernels ready ({warmup():.1f} s), routing kernels ready ({routing:.1f} s): "
        "compiled or loaded from numba's cache"
    )
    return 0


# -- parser -----------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """The ``swarmsearch`` parser with every subcommand (imports no planner)."""
    parser = ArgumentParser(
        prog="swarmsearch", description="Plan coordinated drone-swarm searches."
    )
    parser.add_argument("--version", action="version", version=f"swarmsearch {__version__}")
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
    add_flight_options(gen, geographic=False)
    gen.set_defaults(func=_cmd_generate)

    names = planner_names()
    pl = sub.add_parser("plan", help="plan tours for an instance")
    pl.add_argument(
        "instance", help="INSTANCE.json, a TOP benchmark .txt file, or a PLAN.json (its instance)"
    )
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
    pt.add_argument(
        "files",
        nargs="+",
        metavar="[INSTANCE] PLAN",
        help="PLAN.json (it embeds its instance), or INSTANCE.json (or TOP .txt) and PLAN.json",
    )
    pt.add_argument("-o", "--output", required=True, help="FILE.png or FILE.svg")
    pt.set_defaults(func=_cmd_plot)

    warm = sub.add_parser(
        "warmup", help="compile the swarm planner's and the routing kernels ahead of use"
    )
    warm.set_defaults(func=_cmd_warmup)

    demo = sub.add_parser("demo", help="the paper's Fig. 3-5 setup with all four heuristics")
    demo.add_argument("-o", "--output", default="demo-output", help="folder (default demo-output)")
    demo.set_defaults(func=_cmd_demo)

    for module in _EXTENSIONS:
        add: Callable[[argparse._SubParsersAction], None] = __import__(
            module, fromlist=["add_parsers"]
        ).add_parsers
        add(sub)
    if "serve" in sub.choices:
        # here rather than in swarmsearch.c2.cli, whose owner can move it there
        sub.choices["serve"].set_defaults(preflight=_preflight_serve)
    return parser


def _fail(message: object, code: int = 2) -> int:
    print(f"swarmsearch: error: {one_line(message)}", file=sys.stderr)
    return code


class _CtrlC:
    """Notes every SIGINT while a command runs, so that a library which catches the
    resulting :class:`KeyboardInterrupt` itself (uvicorn does, after its graceful
    shutdown) still ends the command with exit code 130."""

    def __init__(self) -> None:
        self.seen = False
        self._previous: Any = None

    def _handler(self, signum: int, frame: Any) -> None:
        self.seen = True
        raise KeyboardInterrupt

    def __enter__(self) -> _CtrlC:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
        if self.seen and exc[0] is None:
            raise KeyboardInterrupt


def _run(argv: Sequence[str] | None) -> int:
    os.environ.setdefault("MPLBACKEND", "Agg")
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="swarmsearch: %(levelname)s: %(message)s",
    )
    try:
        with _CtrlC() as ctrl:
            preflight = getattr(args, "preflight", None)
            if preflight is not None:
                preflight(args)
            try:
                return int(args.func(args))
            except SystemExit:
                # uvicorn exits 3 when a Ctrl-C lands during its start-up: still a Ctrl-C
                if ctrl.seen:
                    raise KeyboardInterrupt from None
                raise
    except SwarmSearchError as err:
        return _fail(err)
    except OSError as err:  # a file or device the user named: missing, a folder, no access
        return _fail(err)
    except MemoryError:
        return _fail("out of memory", 1)
    except ImportError as err:
        return _fail(f"a package is missing ({err.name or err}): reinstall swarmsearch", 1)
    except Exception as err:
        if args.verbose:
            raise
        return _fail(f"internal error: {type(err).__name__}: {err} (see it with --verbose)", 1)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``swarmsearch`` console script.

    Returns the exit code: 0, 1 (an infeasible plan, or a failure of ours), 2 (bad input,
    in one line on stderr) or 130 (Ctrl-C). argparse's usage errors and ``--help`` end
    in :class:`SystemExit` (code 2 and 0) as usual.
    """
    try:
        return _run(argv)
    except KeyboardInterrupt as stop:
        detail = one_line(stop) if str(stop) else ""
        print("swarmsearch: interrupted" + (f": {detail}" if detail else ""), file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
