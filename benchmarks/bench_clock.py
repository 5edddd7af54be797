"""Benchmark of ``swarm``'s clock (issues 14/19): does ``time_limit`` bound the whole call?

The contract: a call's wall time, set-up included (cost matrices, neighbour lists, seeds),
is at most ``limit + max(5 %, 50 ms)`` at every size (the numba compile excluded:
:func:`~swarmsearch.planners.swarm.warmup` runs first). For every size (200 to 2,000
nodes; 5,000 and 10,000 with ``--big``), 1 and 3 UAVs, time limits 0.2, 1 and 3 s and
``--seeds`` seeds, a fresh uniform field (3 x 3 km, 30 min budgets: the fields where one
UAV overran, issue 19) is planned once through the front door and its wall time is
compared with the limit. Each row reports the largest and the 95th-percentile wall/limit
ratio, the calls over the contract, and the longest stretch between two readings of the
clock inside the kernels (the longest piece of kernel work that cannot stop; the set-up
between its checks is not in it). With ``--busy N`` a second pass runs the same calls
beside N busy loops (``nice -n 5``) to show the clock under load. The load average is
printed and recorded.

Writes ``clock.md`` into a new temporary folder or ``--out DIR``; ``--write`` replaces the
committed one (a full run only: ``--big`` and ``--busy``)::

    python benchmarks/bench_clock.py --out /tmp/clock
    python benchmarks/bench_clock.py --big --busy 1 --write
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from typing import Any

import numpy as np

from _results import add_options, output_dir, write_text
from swarmsearch import generators
from swarmsearch.planners import _swarm_kernels as kern
from swarmsearch.planners import plan
from swarmsearch.planners.swarm import warmup

SIZES, BIG = [200, 400, 1000, 2000], [5000, 10000]
UAVS, LIMITS = [1, 3], [0.2, 1.0, 3.0]
#: The field (m) and the budget (minutes) of every UAV.
SIDE, BUDGET = 3000.0, 30.0
#: The contract's slack: a share of the limit, or seconds, whichever is larger.
SHARE, SLACK = 0.05, 0.05


def allowed(limit: float) -> float:
    """The longest wall time the contract allows for ``limit``."""
    return limit + max(SHARE * limit, SLACK)


class _Gaps:
    """Collects the clock arrays the kernels use, to read their longest stretch."""

    def __init__(self) -> None:
        self.clocks: list[np.ndarray] = []
        self.able = hasattr(kern, "new_clock")  # not before the clock (to measure old code)
        if not self.able:
            return
        self._new = kern.new_clock

        def new_clock(left: float | None = None) -> np.ndarray:
            clock = self._new(left)
            self.clocks.append(clock)
            return clock

        kern.new_clock = new_clock

    def longest(self) -> tuple[float, float]:
        """The longest stretch between two readings since the last call: wall and CPU s."""
        if not self.able:
            return float("nan"), float("nan")
        wall = max((float(c[kern.GAP]) for c in self.clocks), default=0.0)
        cpu = max((float(c[kern.CPU_GAP]) for c in self.clocks), default=0.0)
        self.clocks.clear()
        return wall, cpu


def run_pass(sizes: list[int], seeds: int, gaps: _Gaps, label: str) -> list[dict[str, Any]]:
    """Every call of one pass: a row per (size, UAVs, limit, seed)."""
    rows: list[dict[str, Any]] = []
    for n in sizes:
        for uavs in UAVS:
            for limit in LIMITS:
                for seed in range(seeds):
                    inst = generators.random(
                        n, SIDE, SIDE, n_uavs=uavs, rng=seed, budget_min=BUDGET, budget_max=BUDGET
                    )
                    gaps.longest()
                    began = time.perf_counter()
                    p = plan(inst, "swarm", rng=seed, time_limit=limit)
                    wall = time.perf_counter() - began
                    gap = gaps.longest()
                    if not p.is_feasible():
                        raise SystemExit(f"{label}: infeasible plan on {n} nodes: {p.violations()}")
                    rows.append(
                        {
                            "pass": label, "nodes": n, "uavs": uavs, "limit": limit, "seed": seed,
                            "wall": wall, "gap": gap[0], "cpu_gap": gap[1], "score": p.score,
                            "fallback": "set_up" in p.info, "load": os.getloadavg()[0],
                        }
                    )  # fmt: skip
                    row = rows[-1]
                    print(
                        f"{label} n={n} uavs={uavs} limit={limit:g} seed={seed} wall={wall:.3f} "
                        f"ratio={wall / limit:.2f} gap={1e3 * row['gap']:.1f}ms "
                        f"cpu_gap={1e3 * row['cpu_gap']:.1f}ms "
                        f"score={p.score:g}{' (GB: set-up too long)' if row['fallback'] else ''} "
                        f"load={row['load']:.2f}",
                        flush=True,
                    )
    return rows


def table(rows: list[dict[str, Any]]) -> str:
    """Markdown rows: per size and UAV count, the ratios over every limit and seed."""
    out = [
        "| nodes | UAVs | calls | max wall/limit | p95 | max at 0.2 / 1 / 3 s | over the contract "
        "| longest kernel stretch: wall / CPU (ms) | GB (set-up too long) |",
        "|---:|---:|---:|---:|---:|---|---:|---:|---:|",
    ]
    keys = sorted({(r["nodes"], r["uavs"]) for r in rows})
    for n, uavs in keys:
        part = [r for r in rows if (r["nodes"], r["uavs"]) == (n, uavs)]
        ratios = np.array([r["wall"] / r["limit"] for r in part])
        per = " / ".join(
            f"{max(r['wall'] / r['limit'] for r in part if r['limit'] == lim):.2f}"
            for lim in LIMITS
        )
        over = sum(r["wall"] > allowed(r["limit"]) for r in part)
        gap = 1e3 * max(r["gap"] for r in part)
        cpu = 1e3 * max(r["cpu_gap"] for r in part)
        fell = sum(r["fallback"] for r in part)
        out.append(
            f"| {n:,} | {uavs} | {len(part)} | {ratios.max():.2f} | "
            f"{np.percentile(ratios, 95):.2f} | {per} | {over} | "
            f"{'n/a' if np.isnan(gap) else f'{gap:.1f} / {cpu:.1f}'} | {fell} |"
        )
    return "\n".join(out)


def report(passes: list[tuple[str, list[dict[str, Any]], tuple[float, float]]]) -> str:
    """The Markdown report of every pass, with the load averages."""
    lines = [
        "# swarm's clock: wall time against `time_limit`",
        "",
        "Generated by `benchmarks/bench_clock.py` (a fresh uniform field of 3 x 3 km per call,",
        f"{BUDGET:g} min budgets, through `plan()` after `warmup()`). Contract: wall time at",
        f"most limit + max({SHARE:.0%}, {1e3 * SLACK:g} ms). The kernel stretch is the longest",
        "time between two readings of the clock inside the numba kernels: in wall time (a",
        "pause of the process under load counts) and in the thread's CPU time (the work the",
        "kernels do between two readings, whatever the load). 'GB' counts the calls whose",
        "set-up (cost matrices, neighbour lists) would not have been ready within the limit:",
        "their plan is GB's.",
    ]
    for label, rows, (load0, load1) in passes:
        lines += [
            "",
            f"## {label}",
            "",
            f"Load average (1 min) {load0:.2f} at the start, {load1:.2f} at the end; "
            f"{len(rows)} calls.",
            "",
            table(rows),
        ]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--big", action="store_true", help="also 5,000 and 10,000 nodes")
    parser.add_argument("--seeds", type=int, default=2, help="seeds per case (default 2)")
    parser.add_argument(
        "--busy", type=int, default=0, metavar="N", help="a second pass beside N busy loops"
    )
    add_options(parser)
    args = parser.parse_args()
    if not 1 <= args.seeds <= 20:
        parser.error(f"--seeds: from 1 to 20, got {args.seeds}")
    if not 0 <= args.busy <= 8:
        parser.error(f"--busy: from 0 to 8, got {args.busy}")
    skipped = ([] if args.big else ["no --big"]) + ([] if args.busy else ["no --busy"])
    out = output_dir(parser, args, skipped)
    warmup()
    gaps = _Gaps()
    sizes = SIZES + (BIG if args.big else [])
    passes = []
    load0 = os.getloadavg()[0]
    print(f"load average {load0:.2f}", flush=True)
    rows = run_pass(sizes, args.seeds, gaps, "idle")
    passes.append(("as the machine was", rows, (load0, os.getloadavg()[0])))
    if args.busy:
        loops = [
            subprocess.Popen(["nice", "-n", "5", sys.executable, "-c", "while True: pass"])
            for _ in range(args.busy)
        ]
        try:
            load0 = os.getloadavg()[0]
            rows = run_pass(sizes, args.seeds, gaps, "busy")
        finally:
            for loop in loops:
                loop.kill()
                loop.wait()
        passes.append((f"beside {args.busy} busy loop(s)", rows, (load0, os.getloadavg()[0])))
    for label, rows, _ in passes:
        print(label)
        print(table(rows))
    print(f"load average {os.getloadavg()[0]:.2f}")
    write_text(out, "clock.md", report(passes))


if __name__ == "__main__":
    main()
