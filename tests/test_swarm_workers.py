"""The swarm planner's parallel search chains (the ``workers`` option, issue 14).

No wall-clock assertion: determinism is checked with ``iterations``, the clock by what the
chains' kernels were armed with and by a fake clock that advances per reading.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest

from reference import independent_violations
from swarmsearch import Plan, generators
from swarmsearch.cli import main
from swarmsearch.errors import UnsupportedError
from swarmsearch.planners import _swarm_kernels as kern
from swarmsearch.planners import plan
from swarmsearch.planners import swarm as sw
from test_swarm import assert_trace


@pytest.fixture(autouse=True)
def _warm() -> None:
    """Kernels loaded before a test replaces one (the first call counts their compiles)."""
    sw.warmup()


def _field(seed: int = 5, n: int = 120, uavs: int = 3):
    return generators.random(n, 2000, 3000, n_uavs=uavs, rng=seed, budget_min=4, budget_max=6)


def _chain_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith("swarm-chain")]


def test_two_workers_with_iterations_give_the_same_plan_every_time() -> None:
    inst = _field()
    a = plan(inst, "swarm", rng=11, iterations=70, objective="coverage", workers=2)
    b = plan(inst, "swarm", rng=11, iterations=70, objective="coverage", workers=2)
    assert a.tours == b.tours
    assert a.info["workers"] == 2 and a.info["iterations"] == 140  # 70 per chain
    assert not independent_violations(inst, a.tours)
    # another seed is another search (the chains' seeds come from rng)
    c = plan(inst, "swarm", rng=12, iterations=70, objective="coverage", workers=2)
    assert c.info["iterations"] == 140


@pytest.mark.parametrize("objective", ["latency", "total-time", "makespan"])
def test_every_phase_is_deterministic_and_feasible_with_three_workers(objective: str) -> None:
    inst = _field(seed=6, n=60)
    if objective != "latency":
        inst = inst.replace(budgets=[1e6] * inst.n_uavs)  # full coverage is easy
    a = plan(inst, "swarm", rng=3, iterations=40, objective=objective, workers=3)
    b = plan(inst, "swarm", rng=3, iterations=40, objective=objective, workers=3)
    assert a.tours == b.tours
    assert not independent_violations(inst, a.tours), independent_violations(inst, a.tours)
    assert a.is_feasible(), a.violations()


def test_one_worker_is_one_chain_in_the_calling_thread(monkeypatch) -> None:
    """workers=1 starts no thread and runs exactly ``iterations`` (the search of before)."""

    def no_pool(*args, **kwargs):
        raise AssertionError("workers=1 started a thread pool")

    monkeypatch.setattr(sw, "ThreadPoolExecutor", no_pool)
    inst = _field()
    a = plan(inst, "swarm", rng=11, iterations=70, objective="coverage", workers=1)
    b = plan(inst, "swarm", rng=11, iterations=70, objective="coverage", workers=1)
    assert a.tours == b.tours
    assert a.info["iterations"] == 70 and a.info["workers"] == 1
    with pytest.raises(AssertionError, match="thread pool"):
        plan(inst, "swarm", rng=11, iterations=70, objective="coverage", workers=2)


def test_trace_and_progress_come_from_the_calling_thread_in_time_order() -> None:
    inst = _field()
    calls: list[tuple[float, ...]] = []
    threads: set[str] = set()

    def progress(*point: float) -> None:
        threads.add(threading.current_thread().name)
        calls.append(point)

    p = plan(inst, "swarm", rng=2, iterations=80, objective="coverage", workers=2,
             progress=progress)  # fmt: skip
    assert threads == {threading.current_thread().name}
    assert_trace(inst, p, calls)


def test_every_chain_searches_within_the_deadline(monkeypatch) -> None:
    """Every batch of every chain runs with its own clock armed at the call's deadline."""
    armed: list[tuple[str, int, float]] = []
    real = kern.ils_batch

    def spy(cur, best, cand, pb, *args):
        armed.append((threading.current_thread().name, id(pb[10]), float(pb[10][kern.DEADLINE])))
        return real(cur, best, cand, pb, *args)

    monkeypatch.setattr(kern, "ils_batch", spy)
    inst = _field()
    began = kern.time.perf_counter()
    p = plan(inst, "swarm", rng=0, time_limit=0.6, objective="coverage", workers=2)
    assert p.is_feasible(), p.violations()
    names = {name for name, _, _ in armed}
    assert len(names) == 2  # the caller's chain and one worker thread
    assert len({clock for _, clock, _ in armed}) == 2  # a clock each
    # the kernels' deadline is the call's (set a few microseconds after it began)
    assert all(np.isfinite(d) and d <= began + 0.6 + 0.01 for _, _, d in armed)
    assert not _chain_threads()


class _Clock:
    """A stand-in for the time module whose clock advances ``tick`` per reading."""

    def __init__(self, tick: float) -> None:
        import time

        self.tick, self.now, self._time = tick, time.perf_counter(), time
        self.lock = threading.Lock()

    def perf_counter(self) -> float:
        with self.lock:
            self.now += self.tick
            return self.now

    def __getattr__(self, name: str):
        return getattr(self._time, name)


@pytest.mark.parametrize("limit", [0.2, 1.0])
def test_the_time_limit_holds_on_the_planners_own_clock(monkeypatch, limit: float) -> None:
    """As in test_swarm.py, with two chains: a search that ignored its deadline would run
    on (the test would hang); one that stopped early would read the clock far less."""
    inst = _field(seed=4, n=100)
    clock = _Clock(tick=limit / 30)
    monkeypatch.setattr(sw, "time", clock)
    began = clock.now
    p = plan(inst, "swarm", time_limit=limit, objective="coverage", workers=2)
    spent = clock.now - began
    assert p.is_feasible(), p.violations()
    assert p.info["iterations"] > 0
    assert 0.5 * limit <= spent <= limit + 10 * clock.tick
    assert not _chain_threads()


@pytest.mark.parametrize("where", ["worker", "caller"])
def test_an_error_in_a_chain_surfaces_and_no_thread_is_left(monkeypatch, where: str) -> None:
    real = kern.ils_batch
    main_thread = threading.current_thread()

    class Boom(Exception):
        pass

    def failing(*args):
        in_main = threading.current_thread() is main_thread
        if in_main == (where == "caller"):
            raise Boom(where)
        return real(*args)

    monkeypatch.setattr(kern, "ils_batch", failing)
    with pytest.raises(Boom, match=where):
        plan(_field(), "swarm", rng=0, iterations=200, objective="coverage", workers=2)
    assert not _chain_threads()


def test_an_interrupt_in_the_caller_stops_the_other_chains(monkeypatch) -> None:
    """KeyboardInterrupt in the caller's chain: the worker's chain begins at most the batch
    it was about to run (its round has 4 batches of 8), and the interrupt is raised."""
    real = kern.ils_batch
    main_thread = threading.current_thread()
    worker_ran = threading.Event()
    interrupted = threading.Event()
    after: list[int] = []

    def spy(*args):
        if threading.current_thread() is main_thread:
            if not worker_ran.wait(60):
                raise AssertionError("the worker chain never ran")
            interrupted.set()
            raise KeyboardInterrupt
        if interrupted.is_set():
            after.append(1)
        out = real(*args)
        worker_ran.set()
        return out

    monkeypatch.setattr(kern, "ils_batch", spy)
    with pytest.raises(KeyboardInterrupt):
        plan(_field(), "swarm", rng=0, iterations=10**6, objective="coverage", workers=2)
    assert not _chain_threads()
    assert len(after) <= 1


@pytest.mark.parametrize("bad", [0, -1, 65, 1.5, True, "2"])
def test_bad_workers_are_refused(bad) -> None:
    with pytest.raises(UnsupportedError, match="workers"):
        plan(_field(n=20), "swarm", iterations=2, workers=bad)


def test_default_workers_are_the_cpus_at_most_the_cap() -> None:
    import os

    cpus = len(os.sched_getaffinity(0))
    assert sw.default_workers() == max(1, min(cpus, sw.DEFAULT_WORKERS))
    p = plan(_field(n=20), "swarm", time_limit=0.2)
    assert p.info["workers"] == sw.default_workers()


def test_with_iterations_the_default_is_one_chain_on_any_machine(monkeypatch) -> None:
    # the plan of a seed and an iteration count must not depend on the machine's CPUs
    monkeypatch.setattr(sw, "default_workers", lambda: 2)
    inst = _field()
    p = plan(inst, "swarm", rng=5, iterations=40, objective="coverage")
    assert p.info["workers"] == 1
    assert (
        p.tours == plan(inst, "swarm", rng=5, iterations=40, objective="coverage", workers=1).tours
    )
    assert plan(inst, "swarm", rng=5, time_limit=0.2).info["workers"] == 2


def test_cli_workers_option(tmp_path, capsys) -> None:
    inst_path, plan_path = tmp_path / "i.json", tmp_path / "p.json"
    gen = ["generate", "random", "--nodes", "40", "--uavs", "2", "--budget-min", "4"]
    assert main([*gen, "--budget-max", "5", "-o", str(inst_path)]) == 0
    argv = ["plan", str(inst_path), "-a", "swarm", "-o", str(plan_path), "--option"]
    assert main([*argv, "iterations=16", "--option", "workers=2"]) == 0
    capsys.readouterr()
    p = Plan.load(plan_path)
    assert p.info["workers"] == 2 and p.info["latency_iterations"] >= 0
    plan_path.unlink()
    for bad in ["workers=0", "workers=65", "workers=1.5", "workers=true", "workers=two"]:
        code = main([*argv, bad])
        _, err = capsys.readouterr()
        assert code == 2 and "workers" in err and "Traceback" not in err, (bad, err)
        assert len(err.strip().splitlines()) == 1, err
        assert not plan_path.exists()


def test_processes_that_fill_the_cores_plan_with_one_thread_each(monkeypatch) -> None:
    from swarmsearch.planners import registry

    monkeypatch.setattr(registry, "cpus", lambda: 2)
    assert registry.threads_option("swarm", 2) == {"workers": 1}
    assert registry.threads_option("swarm", 3) == {"workers": 1}
    assert registry.threads_option("swarm", 1) == {}  # the planner's default
    assert registry.threads_option("gb", 2) == {}  # no such option
    monkeypatch.setattr(registry, "cpus", lambda: 8)
    assert registry.threads_option("swarm", 2) == {}


def test_the_experiment_and_the_c2_pass_their_share_of_the_cores(monkeypatch) -> None:
    """The paper experiment's tasks plan with one thread (one process per core); the C2's
    plans with two planning processes on two CPUs too."""
    from swarmsearch.c2 import mission
    from swarmsearch.c2.sim import SimFleet
    from swarmsearch.experiments import runner
    from swarmsearch.experiments.scenario import Experiment, Network
    from swarmsearch.planners import registry

    seen: list[dict] = []
    real = runner.plan

    def spy(inst, name, **kwargs):
        seen.append(kwargs)
        return real(inst, name, **kwargs)

    monkeypatch.setattr(runner, "plan", spy)
    exp = Experiment(
        name="t", networks=(Network("random", "random", 2000, 2000, nodes=20),), fleets=(2,),
        budget_min=4, budget_max=5, speed=10.0, runs=1, seed=0, algorithms=("swarm",),
        time_limit=0.1,
    )  # fmt: skip
    rows = runner.run_task(runner.Task(exp, 0, 2, 0, ("swarm",)))
    assert seen and seen[0]["workers"] == 1 and rows[0]["feasible"]

    monkeypatch.setattr(registry, "cpus", lambda: 2)
    calls: list[dict] = []
    front = mission.swarmsearch.plan

    def spy_front(inst, name, **kwargs):
        calls.append(kwargs)
        return front(inst, name, **kwargs)

    monkeypatch.setattr(mission.swarmsearch, "plan", spy_front)
    inst = _field(n=20, uavs=2)
    engine = mission.MissionEngine("m", inst, SimFleet(inst), planner="swarm")
    engine.initial_plan(processes=2)
    engine.initial_plan()
    assert calls[0]["workers"] == 1 and "workers" not in calls[1]
