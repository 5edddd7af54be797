"""``swarmsearch experiment flights``: the paper's flight test (Fig. 9), flown on a fleet.

Plans of each planner (default GB and DP) for an instance (default: 2 UAVs over a
100 m x 100 m square of 50 nodes, the paper's flight test) are flown on a fleet
backend, ``--repetitions`` times each: the C2 simulator by default (it flies the
instance's flight model, with a seeded consumption bias, noise and gusts on top).
Every plan is flown as planned, without replanning, and sampled every ``--dt``
seconds: waypoints visited and battery used over time per UAV. The figures put the
planned curves (from the instance's flight model) beside the flown ones, as the
paper's Fig. 9a (waypoints visited) and 9b (battery used); ``report.md`` tabulates
planned against flown coverage, flight time and battery.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import swarmsearch
from swarmsearch import generators
from swarmsearch.c2.sim import SimFleet
from swarmsearch.errors import SwarmSearchError
from swarmsearch.experiments.metrics import elapsed_times
from swarmsearch.instance import Instance
from swarmsearch.plan import Plan

#: The paper's flight test: 50 nodes over 100 m x 100 m, 2 UAVs.
NODES, SIDE, UAVS = 50, 100.0, 2
#: Default fleet of the flight test: small quadcopters at 3 m/s with 2.5 min budgets.
SPEED, BUDGET_MIN = 3.0, 2.5


@dataclasses.dataclass
class Flight:
    """One plan flown once: time series per UAV, sampled every ``dt``."""

    planner: str
    repetition: int
    plan: Plan
    times: np.ndarray  # (m,) seconds
    visited: np.ndarray  # (m, K) waypoints visited so far by each UAV
    battery_used: np.ndarray  # (m, K) fraction of a full battery used
    landed: list[float | None]  # per UAV the time it landed (None: it did not)
    depleted: list[int]


def default_instance(seed: int = 0) -> Instance:
    """The flight test's instance: 50 random nodes in a 100 m square, 2 UAVs."""
    inst = generators.random(
        NODES,
        SIDE,
        SIDE,
        n_uavs=UAVS,
        budget_min=BUDGET_MIN,
        budget_max=BUDGET_MIN,
        speed=SPEED,
        rng=seed,
    )
    return inst.replace(name=f"flight test: {NODES} nodes, {SIDE:g} m x {SIDE:g} m, {UAVS} UAVs")


def fly_plan(
    plan: Plan,
    repetition: int,
    *,
    dt: float = 0.5,
    variability: float = 0.1,
    noise: float = 0.03,
    gust: float = 0.0,
) -> Flight:
    """Fly ``plan`` once on the simulator (seeded by ``repetition``) until everyone landed."""
    inst = plan.instance
    fleet = SimFleet(inst, variability=variability, noise=noise, gust=gust, seed=repetition)
    flying = [k for k, tour in enumerate(plan.tours) if inst.flies(tour)]
    for k in flying:
        fleet.upload(k, list(plan.tours[k][1:]))
    horizon = 3.0 * max(max(inst.budgets), 1.0) + 10 * dt
    times, visited, used = [0.0], [np.zeros(inst.n_uavs)], [np.zeros(inst.n_uavs)]
    count = np.zeros(inst.n_uavs)
    landed: list[float | None] = [None if k in flying else 0.0 for k in range(inst.n_uavs)]
    clock = 0.0
    while clock < horizon:
        clock += dt
        battery = np.zeros(inst.n_uavs)
        for tel in fleet.advance(dt):
            count[tel.uav] += len(tel.reached)
            # the simulator always knows its battery; an unknown one would show as unused
            battery[tel.uav] = 1.0 - tel.battery if tel.battery is not None else np.nan
            if tel.mode == "landed" and landed[tel.uav] is None:
                landed[tel.uav] = clock
        times.append(clock)
        visited.append(count.copy())
        used.append(battery)
        if all(v.mode in ("landed", "depleted", "idle") for v in fleet.vehicles):
            break
    return Flight(
        plan.algorithm,
        repetition,
        plan,
        np.array(times),
        np.array(visited),
        np.array(used),
        landed,
        list(fleet.depleted),
    )


def planned_curves(plan: Plan, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Waypoints visited and battery used per UAV at ``times``, per the flight model."""
    inst = plan.instance
    visited = np.zeros((len(times), inst.n_uavs))
    used = np.zeros((len(times), inst.n_uavs))
    for k, tour in enumerate(plan.tours):
        if not inst.flies(tour):
            continue
        at = elapsed_times(plan, k)
        seen: set[int] = set()
        arrivals = []
        for node, t in zip(tour[1:], at[1:], strict=True):
            if node != inst.source and node not in seen:
                seen.add(node)
                arrivals.append(t)
        visited[:, k] = np.searchsorted(np.asarray(arrivals), times, side="right")
        total = plan.tour_times[k]
        budget = inst.budgets[k]
        used[:, k] = np.minimum(times, total) / budget if budget > 0 else 0.0
    return visited, used


def run_flights(
    inst: Instance,
    planners: Sequence[str],
    repetitions: int,
    *,
    seed: int = 0,
    dt: float = 0.5,
    variability: float = 0.1,
    gust: float = 0.0,
    reserve: float = 0.15,
) -> list[Flight]:
    """Plan with each planner (through the front door, keeping ``reserve`` of each budget
    back) and fly each plan ``repetitions`` times."""
    flights = []
    for name in planners:
        plan = swarmsearch.plan(inst, name, rng=seed, reserve=reserve)
        if not plan.is_feasible():
            raise SwarmSearchError(f"{name}: the plan is not feasible: {plan.violations()[0]}")
        for r in range(repetitions):
            flights.append(fly_plan(plan, seed + r, dt=dt, variability=variability, gust=gust))
    return flights


# -- outputs ---------------------------------------------------------------------------------
def series_csv(flights: Sequence[Flight]) -> str:
    """One row per sample, UAV and planned/flown: the data of the figures."""
    out = io.StringIO()
    w = csv.writer(out)
    w.writerow(["planner", "repetition", "kind", "uav", "time_s", "visited", "battery_used"])
    done: set[str] = set()
    for f in flights:
        curves = [("flown", f.repetition, f.visited, f.battery_used)]
        if f.planner not in done:
            done.add(f.planner)
            pv, pu = planned_curves(f.plan, f.times)
            curves.append(("planned", -1, pv, pu))
        for kind, rep, visited, used in curves:
            for i, t in enumerate(f.times):
                for k in range(visited.shape[1]):
                    w.writerow(
                        [f.planner, rep, kind, k + 1, f"{t:.3f}"]
                        + [int(visited[i, k]), f"{used[i, k]:.6f}"]
                    )
    return out.getvalue()


def summary_rows(flights: Sequence[Flight]) -> list[dict[str, Any]]:
    """Per planner: planned against flown waypoints, flight time and battery."""
    rows = []
    for name in dict.fromkeys(f.planner for f in flights):
        mine = [f for f in flights if f.planner == name]
        plan = mine[0].plan
        inst = plan.instance
        flying = [k for k, t in enumerate(plan.tours) if inst.flies(t)]
        planned_nodes = len(plan.visited) - 1
        flown_nodes = [int(f.visited[-1].sum()) for f in mine]
        # flights in which every UAV landed (a UAV that ran out has no flight time)
        flown_time = [
            max((f.landed[k] or 0.0) for k in flying) if flying else 0.0
            for f in mine
            if all(f.landed[k] is not None for k in flying)
        ]
        planned_used = max((plan.tour_times[k] / inst.budgets[k] for k in flying), default=0.0)
        flown_used = [float(f.battery_used[-1].max()) for f in mine]
        rows.append(
            {
                "planner": name,
                "repetitions": len(mine),
                "waypoints_planned": planned_nodes,
                "waypoints_flown_mean": statistics.fmean(flown_nodes),
                "time_planned_s": max((plan.tour_times[k] for k in flying), default=0.0),
                "time_flown_mean_s": statistics.fmean(flown_time) if flown_time else math.nan,
                "battery_planned_max": planned_used,
                "battery_flown_max_mean": statistics.fmean(flown_used),
                "depleted": sum(len(f.depleted) for f in mine),
            }
        )
    return rows


def _seconds(value: float) -> str:
    return "-" if math.isnan(value) else f"{value:.1f}"


def report(inst: Instance, flights: Sequence[Flight], argv: str, figures: Sequence[str]) -> str:
    rows = summary_rows(flights)
    lines = [
        "# Flight test (paper Fig. 9)",
        "",
        f"Instance: {inst.name or 'unnamed'}: {inst.n} nodes, {inst.n_uavs} UAVs, airspeeds "
        + ", ".join(f"{v:g}" for v in inst.speeds)
        + " m/s, budgets "
        + ", ".join(f"{b:.0f}" for b in inst.budgets)
        + " s"
        + ("" if inst.calm else f", wind ({inst.wind[0]:.1f}, {inst.wind[1]:.1f}) m/s")
        + ". Fleet: the C2 simulator (the instance's flight model, per-UAV consumption "
        "bias and noise on top), each plan flown as planned without replanning; plans keep "
        "a reserve of each budget back (`--reserve`).",
        "",
        f"Produced by `swarmsearch experiment flights {argv}`.",
        "",
        "| planner | flights | waypoints planned | flown (mean) | time planned (s) |"
        " flown (mean) | battery planned (max UAV) | flown (mean of max) | ran out |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['planner']} | {r['repetitions']} | {r['waypoints_planned']} |"
            f" {r['waypoints_flown_mean']:.1f} | {r['time_planned_s']:.1f} |"
            f" {_seconds(r['time_flown_mean_s'])} | {r['battery_planned_max']:.1%} |"
            f" {r['battery_flown_max_mean']:.1%} | {r['depleted']} |"
        )
    lines += [
        "",
        "The simulator flies the planner's own flight model: without gusts (`--gust 0`) the",
        "flown times are the planned ones to the sampling step, and the battery differs by",
        "each UAV's consumption bias and noise only.",
        "",
        *(f"![{Path(f).stem}]({Path(f).name})" for f in figures),
        "",
        "Data: `series.csv` (one row per sample, UAV and planned/flown curve).",
        "",
    ]
    return "\n".join(lines)


def write_flights(outdir: Path, inst: Instance, flights: Sequence[Flight], argv: str) -> list[Path]:
    """Write ``series.csv``, the two figures and ``report.md`` into ``outdir``."""
    from swarmsearch.export._common import write_files
    from swarmsearch.plotting.flights import figure_bytes

    figures = figure_bytes(flights)
    files = {"series.csv": series_csv(flights).encode(), **figures}
    files["report.md"] = report(inst, flights, argv, list(figures)).encode()
    return write_files(outdir, files)


# -- command line ----------------------------------------------------------------------------
