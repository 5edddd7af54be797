"""Many simulated missions with random faults, fast-stepped: does anyone run out?

:func:`run_study` flies ``n`` small missions with the mission engine and the simulator
(no server, no wall clock), injects faults at random mission times and checks after
every replan that each flying UAV can still reach the source per the model, that no
visited node is planned again, and at the end how many UAVs ran out of battery away
from the source and how much was covered compared with the offline plan.
"""

from __future__ import annotations

import dataclasses
import statistics
from typing import Any

import numpy as np

import swarmsearch
from swarmsearch import generators
from swarmsearch.c2.mission import MissionEngine
from swarmsearch.c2.sim import FAULTS, SimFleet


@dataclasses.dataclass
class MissionResult:
    """What one simulated mission did."""

    coverage: float
    offline: float
    replans: int
    faults: list[str]
    depleted: int  # ran out away from the source, not counting ``unrecoverable`` ones
    unrecoverable: int  # UAVs a battery drop left unable to reach the source at all
    invariant_violations: list[str]
    clock: float


def _check_replan(engine: MissionEngine, seen: set[int]) -> list[str]:
    """Invariants right after a replan: everyone flying gets home; visited stays visited."""
    bad = []
    for t in engine.tracks:
        if t.status in ("flying", "holding") and t.route:
            need = engine.route_time(t)
            if need > t.available * (1 + 1e-9):
                bad.append(f"UAV {t.uav + 1} needs {need:.1f} s, has {t.available:.1f} s")
            again = (set(t.route) - {engine.instance.source}) & set(engine.visited)
            if again:
                bad.append(f"UAV {t.uav + 1} is sent to visited nodes {sorted(again)}")
    if not seen <= set(engine.visited):
        bad.append("a visited node was forgotten")
    return bad


def _inject(
    engine: MissionEngine, fleet: SimFleet, gen: np.random.Generator
) -> tuple[str, int | None]:
    """A random fault; returns its kind and the UAV it left unable to get home, if any."""
    kind = str(gen.choice(FAULTS))
    alive = [v for v in fleet.vehicles if v.mode in ("idle", "mission", "hold") and not v.silent]
    if kind == "join":
        engine.inject({"kind": kind})
        return kind, None
    if not alive:
        return "none", None
    v = alive[int(gen.integers(len(alive)))]
    fault: dict[str, Any] = {"kind": kind, "uav": v.uav}
    if kind == "battery_drop":
        fault["amount"] = float(gen.uniform(0.05, 0.2))
    engine.inject(fault)
    inst = engine.instance
    home = inst.time_between((v.x, v.y), inst.coords[inst.source], v.uav)
    doomed = kind == "battery_drop" and v.energy < v.bias * (1 + fleet.noise) * home
    return kind, v.uav if doomed else None


def run_mission(
    seed: int,
    *,
    faults: int = 2,
    variability: float = 0.15,
    reserve: float = 0.1,
    planner: str = "dp",
    dt: float = 1.0,
) -> MissionResult:
    """One small random mission with ``faults`` faults at random times."""
    gen = np.random.default_rng(seed)
    rows, cols = int(gen.integers(5, 9)), int(gen.integers(5, 9))
    inst = generators.grid(
        rows,
        cols,
        100.0 * rows,
        100.0 * cols,
        n_uavs=int(gen.integers(2, 5)),
        budget_min=3.0,
        budget_max=5.0,
        rng=seed,
    )
    offline = swarmsearch.plan(inst, planner, reserve=reserve).coverage
    fleet = SimFleet(inst, variability=variability, seed=seed)
    engine = MissionEngine(f"study-{seed}", inst, fleet, planner=planner, reserve=reserve)
    engine.initial_plan()
    engine.start()
    times = sorted(gen.uniform(5.0, 0.6 * min(inst.budgets), size=faults).tolist())
    kinds: list[str] = []
    doomed: set[int] = set()
    bad: list[str] = []
    seen: set[int] = set()
    version = engine.version
    while engine.active and engine.clock < 10 * max(inst.budgets):
        while times and engine.clock >= times[0]:
            times.pop(0)
            kind, uav = _inject(engine, fleet, gen)
            kinds.append(kind)
            if uav is not None:
                doomed.add(uav)
        engine.step(dt)
        if engine.version != version:
            version = engine.version
            bad.extend(_check_replan(engine, seen))
        seen = set(engine.visited)
    engine.take_outbox()
    return MissionResult(
        coverage=engine.coverage,
        offline=offline,
        replans=engine.version - 1,
        faults=kinds,
        depleted=len(set(fleet.depleted) - doomed),
        unrecoverable=len(doomed),
        invariant_violations=bad,
        clock=engine.clock,
    )


def run_study(n: int = 100, seed: int = 0, **options: Any) -> dict[str, Any]:
    """:func:`run_mission` for seeds ``seed .. seed + n - 1``; the summary figures."""
    results = [run_mission(seed + i, **options) for i in range(n)]
    cov = [r.coverage for r in results]
    off = [r.offline for r in results]
    return {
        "missions": n,
        "options": options,
        "faults": sum(len(r.faults) for r in results),
        "fault_kinds": {k: sum(r.faults.count(k) for r in results) for k in FAULTS},
        "replans": sum(r.replans for r in results),
        "depleted": sum(r.depleted for r in results),
        "unrecoverable_faults": sum(r.unrecoverable for r in results),
        "invariant_violations": [v for r in results for v in r.invariant_violations],
        "coverage_mean": statistics.fmean(cov),
        "offline_mean": statistics.fmean(off),
        "coverage_ratio_mean": statistics.fmean(c / o for c, o in zip(cov, off)),
        "coverage_ratio_min": min(c / o for c, o in zip(cov, off)),
    }
