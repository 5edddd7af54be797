"""Does planning with the flight model bring every UAV home? (issue 12)

    python benchmarks/bench_flightmodel.py [--missions 200] [--seed 0] [--write]

Each mission: a grid of 5-8 x 5-8 nodes 100 m apart, 2-4 UAVs with airspeeds drawn
from 9-14 m/s (a mixed fleet) and 3-5 min budgets, a steady wind of 0-8 m/s from a
random direction, take-off 40 m at 3 m/s (13.3 s) and landing at 2 m/s (20 s), 1 s
per waypoint. The C2 simulator flies that truth (±15 % battery consumption per UAV,
±3 % noise per step, 0.5 m/s gusts); the mission engine (planner dp, reserve 10 %,
replans every 30 s and on events) plans and replans with

- **flight model**: the instance as it is (the wind known from a forecast), wind
  estimation on;
- **flight model, wind unknown**: the same but planned in still air at first; the
  engine must find the wind from telemetry (ground speeds along legs, no air data);
- **still air (old model)**: one speed for all (the fleet's mean, rounded), no wind, no
  take-off, landing or waypoint time, no wind estimation - what swarmsearch assumed
  before the flight model.

It counts UAVs that ran out of battery away from the source and the coverage.
``--write`` stores the table in ``benchmarks/results/flightmodel.md`` (and the raw
figures in ``flightmodel.json``).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from swarmsearch import generators
from swarmsearch.c2.mission import MissionEngine
from swarmsearch.c2.sim import SimFleet
from swarmsearch.flight import wind_from
from swarmsearch.instance import Instance

RESULTS = Path(__file__).parent / "results"
ARMS = ("flight model", "flight model, wind unknown", "still air (old model)")


def scenario(seed: int) -> Instance:
    """The true instance of mission ``seed``."""
    gen = np.random.default_rng(seed)
    rows, cols = int(gen.integers(5, 9)), int(gen.integers(5, 9))
    n_uavs = int(gen.integers(2, 5))
    speeds = np.round(gen.uniform(9.0, 14.0, n_uavs), 1)
    inst = generators.grid(
        rows,
        cols,
        100.0 * rows,
        100.0 * cols,
        n_uavs=n_uavs,
        budget_min=3.0,
        budget_max=5.0,
        speed=float(round(speeds.mean())),
        rng=seed,
    )
    wind = wind_from(float(gen.uniform(0.0, 8.0)), float(gen.uniform(0.0, 360.0)))
    return inst.replace(
        name=f"flightmodel-{seed}",
        speeds=speeds.tolist(),
        wind=list(wind),
        takeoff_time=40.0 / 3.0,
        landing_time=40.0 / 2.0,
        waypoint_time=1.0,
    )


def belief(truth: Instance, arm: str) -> Instance:
    """What the engine plans with in ``arm``."""
    if arm == "flight model":
        return truth
    if arm == "flight model, wind unknown":
        return truth.replace(wind=None)
    return Instance(
        truth.coords, truth.source, truth.speed, truth.budgets, name=truth.name
    )  # the old model: one speed, still air, no overheads


def fly(seed: int, arm: str, dt: float = 1.0) -> dict[str, Any]:
    truth = scenario(seed)
    fleet = SimFleet(
        truth,
        variability=0.15,
        noise=0.03,
        gust=0.5,
        seed=seed,
        air_data=arm == "flight model",
    )
    engine = MissionEngine(
        f"fm-{seed}",
        belief(truth, arm),
        fleet,
        planner="dp",
        reserve=0.1,
        estimate_wind=arm != "still air (old model)",
    )
    engine.initial_plan()
    engine.start()
    while engine.active and engine.clock < 10 * max(truth.budgets):
        engine.step(dt)
    events = engine.take_outbox().events
    est = engine.instance.wind
    error = math.hypot(est[0] - truth.wind[0], est[1] - truth.wind[1])
    return {
        "seed": seed,
        "arm": arm,
        "uavs": truth.n_uavs,
        "wind": math.hypot(*truth.wind),
        "depleted": len(fleet.depleted),
        "coverage": engine.coverage,
        "replans": engine.version - 1,
        "wind_events": sum(e["kind"] == "wind" for e in events),
        "wind_error": error,
    }


def summary(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for arm in ARMS:
        mine = [r for r in rows if r["arm"] == arm]
        out.append(
            {
                "arm": arm,
                "missions": len(mine),
                "uavs": sum(r["uavs"] for r in mine),
                "depleted": sum(r["depleted"] for r in mine),
                "missions_with_depleted": sum(r["depleted"] > 0 for r in mine),
                "coverage_mean": statistics.fmean(r["coverage"] for r in mine),
                "replans": sum(r["replans"] for r in mine),
                "wind_events": sum(r["wind_events"] for r in mine),
                "wind_error_mean": statistics.fmean(r["wind_error"] for r in mine),
            }
        )
    return out


def markdown(table: list[dict[str, Any]], args: argparse.Namespace, seconds: float) -> str:
    lines = [
        "# Flight model in C2 missions (issue 12)",
        "",
        f"Machine: {platform.machine()}, Python {platform.python_version()}. Produced by "
        f"`python benchmarks/bench_flightmodel.py --missions {args.missions} --seed {args.seed}"
        f" --write` in {seconds:.0f} s.",
        "",
        __doc__.split("\n\n", 2)[2].split("``--write``")[0].strip(),
        "",
        "| planned with | missions | UAVs | UAVs out of battery | missions with one |"
        " coverage | replans | wind replans | wind error at the end (m/s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in table:
        lines.append(
            f"| {row['arm']} | {row['missions']} | {row['uavs']} | {row['depleted']} |"
            f" {row['missions_with_depleted']} | {row['coverage_mean']:.1%} | {row['replans']} |"
            f" {row['wind_events']} | {row['wind_error_mean']:.2f} |"
        )
    lines += [
        "",
        "*Wind error*: distance between the wind the engine planned with at the end and the",
        "true steady wind (the old model never changes its still-air belief).",
        "",
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--missions", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--write", action="store_true", help="write benchmarks/results/")
    args = parser.parse_args()
    began = time.perf_counter()
    rows = [fly(args.seed + i, arm) for i in range(args.missions) for arm in ARMS]
    seconds = time.perf_counter() - began
    table = summary(rows)
    text = markdown(table, args, seconds)
    print(text)
    if args.write:
        RESULTS.mkdir(exist_ok=True)
        (RESULTS / "flightmodel.md").write_text(text)
        raw = {"summary": table, "missions": rows, "seconds": seconds}
        (RESULTS / "flightmodel.json").write_text(json.dumps(raw, indent=1) + "\n")


if __name__ == "__main__":
    main()
