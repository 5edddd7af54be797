"""Where the benchmark scripts write their results.

By default a script writes into a new temporary folder (or the folder given with
``--out``) and prints where; only ``--write`` replaces the committed results in
``benchmarks/results/``, and only after a complete run: a script that skipped a part
(``--no-paper``, ``--skip-scale``, ...) refuses ``--write``, so a quick look never
truncates a committed table. Hand-written notes below :data:`NOTES` in a committed report
are kept when it is regenerated.
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import tempfile
from collections.abc import Sequence
from pathlib import Path

from swarmsearch.atomic import write_text_atomic

#: The committed results.
RESULTS = Path(__file__).resolve().parent / "results"
#: A report's lines from this marker on are notes written by hand: regeneration keeps them.
NOTES = "<!-- notes: written by hand, kept when the benchmark regenerates this file -->"


def new_parser(doc: str, quick_help: str) -> argparse.ArgumentParser:
    """A benchmark's parser: described by ``doc``'s first line, with ``--quick`` (what
    ``quick_help`` says), ``--only``, ``--write`` and ``--out``."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    add_selection_options(parser, quick_help)
    add_options(parser)
    return parser


def add_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--write`` and ``--out DIR``."""
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--write",
        action="store_true",
        help=f"replace the committed results in {RESULTS} (a complete run only)",
    )
    where.add_argument(
        "--out", type=Path, metavar="DIR", help="folder to write to (default: a new temp folder)"
    )


def output_dir(
    parser: argparse.ArgumentParser, args: argparse.Namespace, skipped: Sequence[str] = ()
) -> Path:
    """The folder this run writes to (created); refuses ``--write`` if parts were skipped.

    ``skipped`` names the options that left a part of the committed results out.
    """
    if args.write:
        if skipped:
            parser.error(
                f"--write replaces the committed results, but {', '.join(skipped)} leaves a "
                "part out: run everything, or write elsewhere with --out"
            )
        RESULTS.mkdir(parents=True, exist_ok=True)
        return RESULTS
    if args.out is not None:
        if args.out.resolve() == RESULTS:
            parser.error(f"--out {args.out}: that is the committed results folder; use --write")
        args.out.mkdir(parents=True, exist_ok=True)
        return args.out
    return Path(tempfile.mkdtemp(prefix="swarmsearch-bench-"))


def write_text(folder: Path, name: str, text: str) -> Path:
    """Write ``folder/name`` atomically, keeping the notes of the file it replaces."""
    path = folder / name
    if path.exists():
        old = path.read_text(encoding="utf-8")
        if NOTES in old:
            text = text.rstrip("\n") + "\n\n" + old[old.index(NOTES) :]
    write_text_atomic(path, text)
    print(f"wrote {path}")
    return path


def write_csv(folder: Path, name: str, rows: list[dict]) -> Path:
    """Write ``rows`` as CSV (header from the first row), atomically."""
    buffer = io.StringIO(newline="")
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    return write_text(folder, name, buffer.getvalue())


def add_limit_options(
    parser: argparse.ArgumentParser, swarm_limits: Sequence[float], pyvrp_limit: float
) -> None:
    """Add ``--limits`` (swarm's, seconds) and ``--pyvrp-limit`` (the baseline's)."""
    parser.add_argument(
        "--limits", nargs="+", type=float, default=list(swarm_limits), help="swarm limits (s)"
    )
    parser.add_argument("--pyvrp-limit", type=float, default=pyvrp_limit, help="PyVRP's (s)")


def checked_limits(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[float, ...]:
    """``args.limits`` as a tuple, after checking it and ``--pyvrp-limit`` (one line, exit 2)."""
    limits = tuple(args.limits)
    if not all(math.isfinite(t) and 0 < t <= 3600 for t in (*limits, args.pyvrp_limit)):
        parser.error("time limits must be finite, positive and at most 3600 s")
    return limits


def partial_flags(
    args: argparse.Namespace, swarm_limits: Sequence[float], pyvrp_limit: float
) -> list[str]:
    """The options of ``args`` that leave a part of a full run out (``--write`` refuses them):
    ``--quick``, ``--only``, and limits other than the defaults."""
    return [
        flag
        for flag, on in (
            ("--quick", args.quick),
            ("--only", bool(args.only)),
            ("--limits", tuple(args.limits) != tuple(swarm_limits)),
            ("--pyvrp-limit", args.pyvrp_limit != pyvrp_limit),
        )
        if on
    ]


def add_selection_options(parser: argparse.ArgumentParser, quick_help: str) -> None:
    """Add ``--quick`` (a small run, ``quick_help`` says which) and ``--only NAME ...``."""
    parser.add_argument("--quick", action="store_true", help=quick_help)
    parser.add_argument("--only", nargs="+", metavar="NAME", help="only these instances")


def selected(
    parser: argparse.ArgumentParser,
    args: argparse.Namespace,
    known: Sequence[str],
    quick: Sequence[str],
) -> list[str]:
    """The instances a run plans: ``--only``'s, else ``--quick``'s, else all ``known``.

    A name ``--only`` gives that is not ``known`` is refused in one line (exit 2) before
    anything runs.
    """
    unknown = sorted(set(args.only or ()) - set(known))
    if unknown:
        parser.error(f"--only: unknown instance {unknown[0]} (known: {', '.join(known)})")
    return list(args.only or (quick if args.quick else known))


def selected_run(
    parser: argparse.ArgumentParser,
    args: argparse.Namespace,
    known: Sequence[str],
    quick: Sequence[str],
) -> tuple[list[str], Path]:
    """The instances this run plans (:func:`selected`) and the folder it writes to
    (:func:`output_dir`, refusing ``--write`` for a partial run)."""
    names = selected(parser, args, known, quick)
    return names, output_dir(parser, args, selection_flags(args))


def selection_flags(args: argparse.Namespace) -> list[str]:
    """The flags of :func:`add_selection_options` this run was given (a partial run:
    ``--write`` refuses it)."""
    return [f for f, on in (("--quick", args.quick), ("--only", bool(args.only))) if on]


def run_heads(heads: Sequence[str]) -> str:
    """Table header cells of planner runs: ``method@limit (s)`` each."""
    return " | ".join(f"{h} (s)" for h in heads)


def run_cells(row: dict, heads: Sequence[str]) -> str:
    """A row's cells under :func:`run_heads`: nodes covered (seconds the call took)."""
    return " | ".join(f"{row[h]:.0f} ({row[h + '_s']:.1f})" for h in heads)
