"""``swarmsearch experiment flights``: the paper's flight test (Fig. 9), flown on a fleet.

Plans of each planner (default GB and DP) for an instance (default: 2 UAVs over a
100 m x 100 m square of 50 nodes, the paper's flight test) are flown on a fleet
backend, ``--repetitions`` times each: the C2 simulator by default (it flies the
instance's flight model, with a seeded consumption bias, noise and gusts on top).
Every plan is flown as planned, without replanning, and sampled every ``--dt``
seconds: waypoints visited and battery used over time per UAV.

On real vehicles (``--fleet mavlink``, one MAVLink connection per UAV,
:func:`fly_on_vehicles`) the mission engine (:class:`swarmsearch.c2.mission.MissionEngine`
over :class:`swarmsearch.c2.mavlink_fleet.MavlinkFleet`) flies each plan in real time:
visits come from the vehicles' evidence, battery from their telemetry, no periodic or
wind replans (the engine still replans on an event: a UAV lost, returning early, a
battery below the model, and each flight says how often). Between flights every
vehicle must be on the ground again. The figures put the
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
import time
from collections.abc import Callable, Sequence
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
from swarmsearch.vehicles.protocol import Fleet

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
    #: The reasons of the plans the mission engine made after the first (vehicles only).
    replans: list[str] = dataclasses.field(default_factory=list)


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


#: Seconds between two looks at the vehicles while waiting for them (real time).
POLL = 0.1
#: Longest real-time step of the mission engine flying the vehicles (whatever ``dt``).
STEP = 0.25


def fly_on_vehicles(
    plan: Plan,
    repetition: int,
    fleet: Fleet,
    *,
    planner: str,
    dt: float = 0.5,
    reserve: float = 0.15,
    progress: Callable[[str], None] | None = None,
) -> Flight:
    """Fly ``plan`` once on real vehicles (``fleet`` flies in real time) with the mission
    engine (stepped at least every :data:`STEP` s), sampling every ``dt`` wall seconds
    until it ends (every UAV down).

    Waypoints visited are the engine's visits (each from the vehicle's evidence), the
    battery used is the drop of each UAV's fresh battery reading since the start (NaN
    while it reports none). A flight that outlasts three budgets is aborted (every UAV
    returns to launch) and flown to its end.

    Raises
    ------
    SwarmSearchError
        If the mission could not start (no UAV took off: the refusals are quoted).
    """
    from swarmsearch.c2.mission import MissionEngine

    inst = plan.instance
    say = progress or (lambda _text: None)
    engine = MissionEngine(
        f"{planner}-{repetition}",
        inst,
        fleet,
        planner=planner,
        reserve=reserve,
        replan_every=math.inf,
        estimate_wind=False,
    )
    engine.initial_plan(plan)
    engine.start()
    flying = [k for k, tour in enumerate(plan.tours) if inst.flies(tour)]
    began = engine.clock
    start: list[float | None] = [None] * inst.n_uavs
    times, visited, used = [], [], []
    landed: list[float | None] = [None if k in flying else 0.0 for k in range(inst.n_uavs)]
    horizon = 3.0 * max(max(inst.budgets), 1.0)
    period = min(dt, STEP)  # the engine supervises at least every STEP s
    next_sample = 0.0
    while True:
        tick = time.monotonic()
        engine.step(period)
        clock = engine.clock - began
        down = engine.state == "paused" or not engine.active
        if clock + 1e-9 < next_sample and not down:
            time.sleep(max(period - (time.monotonic() - tick), 0.0))
            continue
        next_sample += dt
        count = np.zeros(inst.n_uavs)
        for node, (_, k) in engine.visited.items():
            if node != inst.source:
                count[k] += 1
        battery = np.full(inst.n_uavs, np.nan)
        for t in engine.tracks:
            if not t.stale and t.last_seen == engine.clock:  # reported now, not the prior
                start[t.uav] = t.battery if start[t.uav] is None else start[t.uav]
                battery[t.uav] = float(start[t.uav] or 0.0) - t.battery
            if t.status == "home" and landed[t.uav] is None:
                landed[t.uav] = clock
        times.append(clock)
        visited.append(count)
        used.append(battery)
        if down:
            break  # down everywhere (completed, or aborted and landed), or no take-off
        if clock > horizon and engine.state == "running":
            say(f"{planner} repetition {repetition}: still flying after {clock:.0f} s: RTL")
            engine.abort()
        time.sleep(max(period - (time.monotonic() - tick), 0.0))
    if engine.state == "paused":  # nobody could take off
        refusals = [e["message"] for e in engine.outbox.events if e["kind"] == "refused"]
        engine.abort()
        raise SwarmSearchError(
            f"{planner} repetition {repetition}: no UAV took off: "
            + ("; ".join(refusals) or "see the vehicles")
        )
    depleted = [t.uav for t in engine.tracks if t.status == "depleted"]
    return Flight(
        planner,
        repetition,
        plan,
        np.array(times),
        np.array(visited),
        np.array(used),
        landed,
        depleted,
        replans=[p["reason"] for p in engine.outbox.plans[1:]],
    )


def wait_on_the_ground(fleet: Fleet, n_uavs: int, timeout: float) -> None:
    """Wait (up to ``timeout`` s) until every vehicle reports, fresh, that it is down
    (``landed`` or ``idle``); reports taken meanwhile are dropped (a visit or a text
    from the flight before is no part of the next one).

    Raises
    ------
    SwarmSearchError
        Naming the vehicles still in the air or silent.
    """
    deadline = time.monotonic() + timeout
    down: dict[int, str] = {}
    while True:
        for tel in fleet.advance(POLL):
            down[tel.uav] = (tel.mode or "unknown") if not tel.stale else "stale"
        waiting = [k for k in range(n_uavs) if down.get(k) not in ("landed", "idle")]
        if not waiting:
            return
        if time.monotonic() > deadline:
            raise SwarmSearchError(
                "flights: not every vehicle is on the ground: "
                + ", ".join(f"UAV {k + 1} {down.get(k, 'silent')}" for k in waiting)
            )
        time.sleep(POLL)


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
    connections: Sequence[str] | None = None,
    fleet_options: dict[str, Any] | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[Flight]:
    """Plan with each planner (through the front door, keeping ``reserve`` of each budget
    back) and fly each plan ``repetitions`` times: on the simulator, or with
    ``connections`` (one MAVLink connection URL per UAV) on those vehicles
    (:func:`fly_on_vehicles`; ``fleet_options`` as a ``mavlink`` fleet takes them),
    waiting for every vehicle to be on the ground before each flight."""
    plans = []
    for name in planners:  # every plan first: a planner failing flies nothing
        plan = swarmsearch.plan(inst, name, rng=seed, reserve=reserve)
        if not plan.is_feasible():
            raise SwarmSearchError(f"{name}: the plan is not feasible: {plan.violations()[0]}")
        plans.append((name, plan))
    if connections is None:
        return [
            fly_plan(plan, seed + r, dt=dt, variability=variability, gust=gust)
            for _, plan in plans
            for r in range(repetitions)
        ]
    from swarmsearch.c2.mavlink_fleet import MavlinkFleet

    say = progress or (lambda _text: None)
    options: dict[str, Any] = {**(fleet_options or {}), "connections": list(connections)}
    flights = []
    total = len(plans) * repetitions
    for i, (name, plan) in enumerate(p for p in plans for _ in range(repetitions)):
        r = i % repetitions
        what = f"flight {i + 1}/{total} ({name} {r + 1}/{repetitions})"
        # a fleet (its links) per flight, as the C2 makes one per mission: what a link
        # learnt in one flight (it has flown, its mission) is no part of the next
        fleet = MavlinkFleet(inst, options)
        try:
            say(f"{what}: waiting for every vehicle on the ground")
            wait_on_the_ground(fleet, inst.n_uavs, fleet.timeout + fleet.ready_timeout)
            say(f"{what}: flying")
            flight = fly_on_vehicles(
                plan, seed + r, fleet, planner=name, dt=dt, reserve=reserve, progress=say
            )
        finally:
            fleet.close()
        flights.append(flight)
        say(
            f"{what}: {int(flight.visited[-1].sum())} waypoints in {flight.times[-1]:.0f} s, "
            f"{len(flight.replans)} replan(s), ran out: {len(flight.depleted)}"
        )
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
        flown_used = [float(_last_known(f.battery_used).max()) for f in mine]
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


def _last_known(series: np.ndarray) -> np.ndarray:
    """Per column of ``(m, K)`` samples the last finite one (0 if none)."""
    out = np.zeros(series.shape[1])
    for k in range(series.shape[1]):
        known = series[np.isfinite(series[:, k]), k]
        out[k] = known[-1] if len(known) else 0.0
    return out


def _seconds(value: float) -> str:
    return "-" if math.isnan(value) else f"{value:.1f}"


def report(
    inst: Instance,
    flights: Sequence[Flight],
    argv: str,
    figures: Sequence[str],
    fleet: str | None = None,
) -> str:
    """The experiment's ``report.md``; ``fleet`` names real vehicles (``None``: the
    simulator)."""
    rows = summary_rows(flights)
    if fleet is None:
        flown = (
            "Fleet: the C2 simulator (the instance's flight model, per-UAV consumption "
            "bias and noise on top), each plan flown as planned without replanning; "
        )
    else:
        reasons = [r for f in flights for r in f.replans]
        why = "; ".join(dict.fromkeys(reasons))
        flown = (
            f"Fleet: {fleet}, each plan flown in real time by the mission engine without "
            f"periodic or wind replans ({len(reasons)} replan(s) on events in all"
            + (f": {why}" if why else "")
            + "); visits are "
            "the vehicles' evidence, battery their own readings (used since take-off); "
        )
    lines = [
        "# Flight test (paper Fig. 9)",
        "",
        f"Instance: {inst.name or 'unnamed'}: {inst.n} nodes, {inst.n_uavs} UAVs, airspeeds "
        + ", ".join(f"{v:g}" for v in inst.speeds)
        + " m/s, budgets "
        + ", ".join(f"{b:.0f}" for b in inst.budgets)
        + " s"
        + ("" if inst.calm else f", wind ({inst.wind[0]:.1f}, {inst.wind[1]:.1f}) m/s")
        + ". "
        + flown
        + "plans keep a reserve of each budget back (`--reserve`).",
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
    lines += [""]
    if fleet is None:
        lines += [
            "The simulator flies the planner's own flight model: without gusts (`--gust 0`)",
            "the flown times are the planned ones to the sampling step, and the battery",
            "differs by each UAV's consumption bias and noise only.",
            "",
        ]
    else:
        lines += [
            "Flown times are wall-clock seconds from the start of each flight; waypoints",
            "count what the vehicles reported reaching (MISSION_ITEM_REACHED, mission",
            "progress, positions within the reach radius).",
            "",
        ]
    lines += [
        *(f"![{Path(f).stem}]({Path(f).name})" for f in figures),
        "",
        "Data: `series.csv` (one row per sample, UAV and planned/flown curve).",
        "",
    ]
    return "\n".join(lines)


def write_flights(
    outdir: Path,
    inst: Instance,
    flights: Sequence[Flight],
    argv: str,
    fleet: str | None = None,
) -> list[Path]:
    """Write ``series.csv``, the two figures and ``report.md`` into ``outdir`` (``fleet``
    as :func:`report` takes it)."""
    from swarmsearch.export._common import write_files
    from swarmsearch.plotting.flights import figure_bytes

    figures = figure_bytes(flights)
    files = {"series.csv": series_csv(flights).encode(), **figures}
    files["report.md"] = report(inst, flights, argv, list(figures), fleet).encode()
    return write_files(outdir, files)


# -- command line ----------------------------------------------------------------------------
