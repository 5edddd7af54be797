"""``swarmsearch experiment top``: a planner on the TOP benchmark (Chao, Golden & Wasil).

Each instance is planned in a Dask worker, its plan checked with the independent
:class:`~swarmsearch.plan.Plan` figures and its score compared with the reference score
of the benchmark folder's ``reference-scores.txt``. Output: ``results.csv`` (one row per
instance), ``summary.md`` (per set) and, for every verified score above the reference,
the plan as JSON.
"""

from __future__ import annotations

import argparse
import csv
import logging
import os
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from swarmsearch.argtypes import positive_float, positive_int
from swarmsearch.atomic import write_text_atomic
from swarmsearch.errors import SwarmSearchError
from swarmsearch.planners.registry import planner_names, threads_option

logger = logging.getLogger("swarmsearch")

#: Environment variable naming the benchmark folder.
ENV_DIR = "SWARMSEARCH_TOP_DIR"
#: Sets run by default (set 7 is the largest and is left out).
DEFAULT_GLOB = "p[1-6].*.txt"
ABOVE = "above reference — verified plan saved"
COLUMNS = ("instance", "set", "reference", "score", "gap_pct", "time_s", "feasible", "note")


def add_parser(group: argparse._SubParsersAction) -> None:
    """Add the ``top`` subcommand."""
    names = planner_names()
    p = group.add_parser("top", help="run a planner over the TOP benchmark instances")
    p.add_argument(
        "--benchmarks",
        type=Path,
        default=None,
        help=f"benchmark folder (default ${ENV_DIR}, else shared/benchmarks/top next to "
        f"the clone: {default_benchmark_dir()})",
    )
    p.add_argument("--instances", default=DEFAULT_GLOB, help=f"file glob (default {DEFAULT_GLOB})")
    p.add_argument(
        "--algorithm",
        "-a",
        default="swarm",
        choices=names,
        metavar="NAME",
        help=f"one of: {', '.join(names)} (default swarm)",
    )
    p.add_argument("--time-limit", type=positive_float, default=None, help="seconds per instance")
    p.add_argument("--workers", type=positive_int, default=1, help="Dask workers (default 1)")
    p.add_argument("--seed", type=int, default=0, help="planner seed (default 0)")
    p.add_argument(
        "-o", "--output", "--outdir", dest="output", type=Path, required=True, metavar="OUTDIR",
        help="output folder (--outdir: the former name)",
    )  # fmt: skip
    p.set_defaults(func=handler)


def default_benchmark_dir() -> Path:
    """``shared/benchmarks/top`` next to the clone this package runs from.

    Resolved from this file (``<clone>/src/swarmsearch/experiments/top.py``), not from
    the current folder, so the command finds it wherever it is run.
    """
    return Path(__file__).resolve().parents[4] / "shared" / "benchmarks" / "top"


def benchmark_dir(given: Path | None) -> Path:
    """The benchmark folder: the option, else the environment variable, else the default."""
    if given is not None:
        return given
    if os.environ.get(ENV_DIR):
        return Path(os.environ[ENV_DIR])
    return default_benchmark_dir()


def read_references(folder: Path) -> dict[str, float]:
    """Reference scores by instance file name."""
    out = {}
    for line in (folder / "reference-scores.txt").read_text(encoding="utf-8").splitlines():
        parts = line.split()
        if len(parts) == 2:
            out[parts[0]] = float(parts[1])
    return out


def run_one(
    path: str,
    reference: float,
    *,
    algorithm: str,
    time_limit: float | None,
    seed: int,
    outdir: str,
    options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Plan one instance, check it, and save the plan when it beats the reference."""
    from swarmsearch.errors import InfeasibleError
    from swarmsearch.instance import Instance
    from swarmsearch.planners import plan

    instance = Instance.load(path)
    row = {
        "instance": Path(path).name,
        "set": Path(path).name.split(".")[0],
        "reference": reference,
    }
    try:
        result = plan(instance, algorithm, rng=seed, time_limit=time_limit, **(options or {}))
    except InfeasibleError as err:  # e.g. tmax below the start-to-end distance: score 0
        gap = 100.0 if reference > 0 else 0.0
        return {
            **row,
            "score": 0.0,
            "gap_pct": gap,
            "time_s": 0.0,
            "feasible": True,
            "note": f"no tours possible: {err}",
        }
    feasible = result.is_feasible()
    score = result.score
    gap = 100.0 * (reference - score) / reference if reference > 0 else 0.0
    note = "" if feasible else "; ".join(result.violations())
    if feasible and score > reference + 1e-9:
        note = ABOVE
        result.save(Path(outdir) / f"{Path(path).stem}.{algorithm}.json")
    return {
        **row,
        "score": score,
        "gap_pct": round(gap, 4),
        "time_s": round(float(result.runtime or 0.0), 4),
        "feasible": feasible,
        "note": note,
    }


def warm_up(algorithm: str) -> None:
    """Load (or compile) a planner's numba kernels before the timed runs."""
    if algorithm == "swarm":
        from swarmsearch.planners.swarm import warmup

        warmup()


def summarise(rows: Iterable[dict[str, Any]]) -> str:
    """The per-set Markdown table: instances, mean and max gap, mean time, infeasible count."""
    by_set: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        by_set.setdefault(row["set"], []).append(row)
    lines = [
        "| set | instances | mean gap % | max gap % | mean time s | infeasible | above ref. |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in sorted(by_set):
        group = by_set[name]
        gaps = [r["gap_pct"] for r in group]
        lines.append(
            f"| {name} | {len(group)} | {sum(gaps) / len(gaps):.3f} | {max(gaps):.3f} | "
            f"{sum(r['time_s'] for r in group) / len(group):.2f} | "
            f"{sum(not r['feasible'] for r in group)} | {sum(r['note'] == ABOVE for r in group)} |"
        )
    return "\n".join(lines) + "\n"


def _check(args: argparse.Namespace) -> tuple[list[Path], dict[str, float]]:
    """Every check that can fail, done before Dask starts or a file is written."""
    from swarmsearch.planners import get_planner

    spec = get_planner(args.algorithm)
    if args.time_limit is not None and not spec.time_limit:
        raise SwarmSearchError(f"--time-limit: {spec.name} does not take a time limit")
    if args.output.exists() and not args.output.is_dir():
        raise SwarmSearchError(f"-o {args.output}: is a file, not a folder")
    folder = benchmark_dir(args.benchmarks)
    if not folder.is_dir():
        raise SwarmSearchError(
            f"no TOP benchmark folder at {folder} (use --benchmarks or ${ENV_DIR})"
        )
    if not (folder / "reference-scores.txt").is_file():
        raise SwarmSearchError(f"{folder}: no reference-scores.txt in this folder")
    refs = read_references(folder)
    files = sorted(p for p in folder.glob(args.instances) if p.name in refs)
    if not files:
        raise SwarmSearchError(f"no benchmark files match {args.instances} in {folder}")
    return files, refs


def handler(args: argparse.Namespace) -> int:
    """Run the experiment; returns the exit code (1 if any plan is infeasible)."""
    files, refs = _check(args)
    from dask.distributed import as_completed
    from tqdm import tqdm

    from swarmsearch.experiments.runner import dask_client

    args.output.mkdir(parents=True, exist_ok=True)
    rows = []
    # the paper experiment's client: workers that ignore Ctrl-C (the main process stops
    # them), Dask's start-up chatter kept out of the log
    # a planner's threads (swarm's chains): one each when the processes fill the cores
    options = threads_option(args.algorithm, args.workers)
    with dask_client(workers=args.workers) as client:
        client.run(warm_up, args.algorithm)  # keep numba's cache load out of the timings
        futures = client.map(
            run_one, [str(p) for p in files], [refs[p.name] for p in files],
            algorithm=args.algorithm, time_limit=args.time_limit, seed=args.seed,
            outdir=str(args.output), options=options, pure=False,
        )  # fmt: skip
        done = as_completed(futures)
        progress = tqdm(done, total=len(futures), desc="top", disable=not sys.stderr.isatty())
        for future in progress:
            rows.append(future.result())
    rows.sort(key=lambda r: _natural(r["instance"]))
    write_text_atomic(args.output / "results.csv", _csv_text(rows))
    write_text_atomic(args.output / "summary.md", summarise(rows))
    for row in rows:
        if row["note"] == ABOVE:
            logger.warning(
                "%s: %s (%.1f > %.1f)", row["instance"], ABOVE, row["score"], row["reference"]
            )
    print(summarise(rows), end="")
    return 1 if any(not r["feasible"] for r in rows) else 0


def _csv_text(rows: list[dict[str, Any]]) -> str:
    import io

    buffer = io.StringIO(newline="")
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS)
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def _natural(name: str) -> tuple[str, ...]:
    """Sort key putting p2.10 after p2.9."""
    return tuple(part.rjust(8) for part in name.split("."))
