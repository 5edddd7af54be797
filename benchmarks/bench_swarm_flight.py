"""swarm with the flight model (issues 12 and 14): speed against older code, clock, latency.

Three short measurements, written to ``benchmarks/results/swarm-flight.md``:

1. **Speed on calm instances** against another checkout of the package (``--base``, e.g.
   the commit before the flight-model kernels, unpacked with ``git archive``): the same
   instances, seeds and fixed iteration count (objective ``coverage``, so both codes run
   the same search), CPU seconds of the process (less sensitive to a loaded machine than
   wall time), run in alternation ``--rounds`` times. The ratio is new / base time.
2. **Clock**: wall time of ``plan(..., time_limit=L)`` at 600 / 2,000 / 5,000 nodes, the
   cost matrix included (a fresh instance per call).
3. **Hard random fields** (600 nodes, budgets U[8, 12] min, 3-4 UAVs): nodes visited at
   1 s and 3 s, against ``--base`` (the old schedule cooled over the given limit; the
   new one follows the iteration count), objective ``coverage``.
4. **Latency objective** against ``coverage`` and ``makespan`` on loose budgets: mean time
   to first sight, last waypoint seen, idle UAVs.

::

    git archive 9889a02 src | tar -x -C /tmp/swarm-base
    python benchmarks/bench_swarm_flight.py --base /tmp/swarm-base/src
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).parent / "results"

NOTES = """
Notes. Speed: `--base` was `git archive 9889a02 src` (the code before this change), both
run with objective `coverage` (the base's default), the same seeds and 200 iterations;
CPU seconds of each worker process, averaged over 2 alternating rounds. The new kernels
are faster because the hot helpers take the arrays they need instead of the large
state tuples; the search differs slightly (the temperature now follows the iteration
count, not the share of the run), hence the small coverage differences.
Clock: a fresh instance per call, so every row pays `Instance.cost_matrix` (numpy,
in `instance.py`): it is most of the set-up above 600 nodes (about 0.5 s at 2,000 nodes
and several seconds at 5,000 on this loaded 2-core machine) and cannot be cut short;
everything after it is checked against the limit. Hard fields: one seed per field, so
read the sums, not single cells. Latency: `latency` is the default.
"""

SPEED_CASES: list[tuple[str, str, int, int, float, float, int]] = [
    ("random 600, K=4", "random", 600, 4, 20, 30, 0),
    ("grid 600, K=4", "grid", 600, 4, 20, 30, 0),
    ("random 300, K=3, tight", "random", 300, 3, 6, 9, 2),
]


def _instance(kind: str, n: int, k: int, low: float, high: float, seed: int) -> Any:
    from swarmsearch import generators

    if kind == "grid":
        return generators.grid(20, 30, 2000, 3000, n_uavs=k, rng=seed)
    return generators.random(n, 2000, 3000, n_uavs=k, rng=seed, budget_min=low, budget_max=high)


def speed_worker(iterations: int) -> None:
    """Run in a subprocess (either code): print one JSON line of CPU seconds per case."""
    import swarmsearch
    from swarmsearch.planners.swarm import warmup

    warmup()
    out = {}
    for label, kind, n, k, low, high, seed in SPEED_CASES:
        inst = _instance(kind, n, k, low, high, seed)
        began = time.process_time()
        cover = []
        for seed in range(2):
            p = swarmsearch.plan(inst, "swarm", rng=seed, iterations=iterations,
                                 objective="coverage")  # fmt: skip
            cover.append(p.coverage)
        out[label] = {"cpu_s": time.process_time() - began, "coverage": sum(cover) / 2}
    print(json.dumps(out))


HARD_CASES = [(1, 3), (2, 4), (3, 3)]


def hard_worker(limit: float) -> None:
    """Run in a subprocess (either code): nodes visited per hard field at ``limit``."""
    import swarmsearch
    from swarmsearch import generators
    from swarmsearch.planners.swarm import warmup

    warmup()
    out = {}
    for seed, k in HARD_CASES:
        inst = generators.random(600, 2000, 3000, n_uavs=k, rng=seed, budget_min=8, budget_max=12)
        p = swarmsearch.plan(inst, "swarm", rng=0, time_limit=limit, objective="coverage")
        out[f"random 600 #{seed}, K={k}"] = len(p.visited)
    print(json.dumps(out))


def hard_table(base: str, limits: tuple[float, ...]) -> str:
    here = str(Path(__file__).parents[1] / "src")
    lines = ["| field | " + " | ".join(f"base {t:g} s | new {t:g} s" for t in limits) + " |"]
    lines.append("|---" * (1 + 2 * len(limits)) + "|")
    cells: dict[str, list[str]] = {}
    for limit in limits:
        for path in (base, here):
            for label, visited in _run_worker(path, limit, "--hard").items():
                cells.setdefault(label, []).append(str(visited))
    for label, row in cells.items():
        lines.append(f"| {label} | " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def _run_worker(pythonpath: str, arg: float, flag: str = "--worker") -> dict:
    env = dict(os.environ, PYTHONPATH=pythonpath)
    cmd = [sys.executable, __file__, flag, str(arg)]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def speed_table(base: str, rounds: int, iterations: int) -> str:
    here = str(Path(__file__).parents[1] / "src")
    sums: dict[str, dict[str, list[float]]] = {}
    for _ in range(rounds):
        for name, path in (("base", base), ("new", here)):
            for label, row in _run_worker(path, iterations).items():
                cell = sums.setdefault(label, {}).setdefault(name, [0.0, 0.0])
                cell[0] += row["cpu_s"] / rounds
                cell[1] = row["coverage"]
    lines = [
        f"| instance (2 seeds x {iterations} iterations) | base CPU s | new CPU s | new/base "
        "| coverage base / new |",
        "|---|---|---|---|---|",
    ]
    total = [0.0, 0.0]
    for label, cells in sums.items():
        b, n = cells["base"], cells["new"]
        total[0] += b[0]
        total[1] += n[0]
        lines.append(
            f"| {label} | {b[0]:.2f} | {n[0]:.2f} | {n[0] / b[0]:.2f} | "
            f"{100 * b[1]:.2f} % / {100 * n[1]:.2f} % |"
        )
    lines.append(f"| all | {total[0]:.2f} | {total[1]:.2f} | {total[1] / total[0]:.2f} | |")
    return "\n".join(lines) + "\n"


def clock_table(limits: tuple[float, ...]) -> str:
    import swarmsearch
    from swarmsearch import generators
    from swarmsearch.planners.swarm import warmup

    warmup()
    lines = ["| nodes | limit s | wall s | coverage | iterations |", "|---|---|---|---|---|"]
    for n in (600, 2000, 5000):
        side = 2000 * (n / 600) ** 0.5
        for limit in limits:
            inst = generators.random(n, side, 1.5 * side, n_uavs=4, rng=1)
            began = time.perf_counter()
            p = swarmsearch.plan(inst, "swarm", time_limit=limit)
            wall = time.perf_counter() - began
            lines.append(
                f"| {n} | {limit:g} | {wall:.3f} | {100 * p.coverage:.1f} % | "
                f"{p.info.get('iterations', 0) + p.info.get('latency_iterations', 0)} |"
            )
            print(lines[-1], flush=True)
    return "\n".join(lines) + "\n"


def latency_table(limit: float) -> str:
    import swarmsearch
    from swarmsearch import generators

    cases = [
        ("random 150, K=3", generators.random(150, 1500, 1500, n_uavs=3, rng=1,
                                              budget_min=15, budget_max=20)),
        ("grid 144, K=4", generators.grid(12, 12, 1200, 1200, n_uavs=4, rng=2,
                                          budget_min=15, budget_max=20)),
        ("random 600, K=4", generators.random(600, 2000, 3000, n_uavs=4, rng=0,
                                              budget_min=40, budget_max=50)),
    ]  # fmt: skip
    lines = [
        f"| instance | objective ({limit:g} s) | coverage | latency min | last seen min "
        "| last home min | idle UAVs |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, inst in cases:
        for objective in ("coverage", "makespan", "latency"):
            p = swarmsearch.plan(inst, "swarm", time_limit=limit, objective=objective)
            idle = sum(len(t) <= 2 for t in p.tours)
            lines.append(
                f"| {label} | {objective} | {100 * p.coverage:.1f} % | {p.latency / 60:.2f} | "
                f"{p.last_sight / 60:.2f} | {p.makespan / 60:.2f} | {idle} |"
            )
            print(lines[-1], flush=True)
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", help="src folder of the code to compare speed with")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--iterations", type=int, default=200)
    ap.add_argument("--worker", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--hard", type=float, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker is not None:
        speed_worker(args.worker)
        return
    if args.hard is not None:
        hard_worker(args.hard)
        return
    parts = [f"# swarm with the flight model\n\nload average at start: {os.getloadavg()}\n"]
    if args.base:
        parts.append(
            "\n## Speed on calm instances (CPU seconds, new / base)\n\n"
            + speed_table(args.base, args.rounds, args.iterations)
        )
    if args.base:
        parts.append(
            "\n## Hard random fields: nodes visited (objective coverage)\n\n"
            + hard_table(args.base, (1.0, 3.0))
        )
    parts.append("\n## Clock: wall time of a call, set-up included\n\n" + clock_table((0.1, 1.0)))
    parts.append("\n## Latency objective (loose budgets)\n\n" + latency_table(1.0))
    parts.append(f"\nload average at end: {os.getloadavg()}\n")
    parts.append(NOTES)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "swarm-flight.md").write_text("".join(parts), encoding="utf-8")
    print("".join(parts))


if __name__ == "__main__":
    main()
