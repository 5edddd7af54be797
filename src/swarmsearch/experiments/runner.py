"""Running an experiment on Dask distributed, with a resumable raw table.

One task is one (network, fleet size, draw): it builds the instance and runs every
requested planner on it, returning one row of metrics per plan. Tasks are pure
functions of their arguments, so the table does not depend on the number of workers
or the order in which tasks finish (only the run-time column does).

Rows are appended to ``raw.csv`` as tasks finish (flushed), so an interrupted run
keeps what it finished; running again skips the (network, fleet, draw, algorithm)
keys already in the file. ``config.json`` records the experiment, and a folder
holding another experiment's results is refused.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import logging
import os
import signal
import threading
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, TextIO

from swarmsearch.errors import SwarmSearchError
from swarmsearch.experiments import metrics
from swarmsearch.experiments.scenario import Experiment, build_instance, planner_rng
from swarmsearch.instance import read_json, write_json_atomic
from swarmsearch.planners import available_planners, plan

logger = logging.getLogger("swarmsearch")

RAW = "raw.csv"
CONFIG = "config.json"

#: Columns identifying one plan.
KEY = ("network", "uavs", "draw", "algorithm")
#: Columns of the raw table, in order.
COLUMNS = (
    *KEY,
    "kind",
    "network_index",
    "seed",
    "instance_digest",
    "nodes",
    "visited",
    "coverage",
    "runtime_s",
    "flight_total_s",
    "flight_mean_s",
    "flight_max_s",
    "budget_total_s",
    "tour_times_s",
    "budgets_s",
    "mean_node_distance_m",
    "battery30_distance_m",
    "battery25_distance_m",
    "feasible",
)
#: Columns that vary from run to run of the same experiment.
TIMING_COLUMNS = ("runtime_s",)

Key = tuple[str, int, int, str]


class OutdirError(SwarmSearchError):
    """The output folder cannot be used for this experiment."""


@dataclasses.dataclass(frozen=True)
class Task:
    """One (network, fleet size, draw) and the planners still to run on it."""

    experiment: Experiment
    network: int
    uavs: int
    draw: int
    algorithms: tuple[str, ...]


def run_task(task: Task) -> list[dict[str, Any]]:
    """Build the task's instance, run its planners and return one metrics row per plan."""
    exp = task.experiment
    inst = build_instance(exp, task.network, task.draw, task.uavs)
    net = exp.networks[task.network]
    known = available_planners()
    rows = []
    for name in task.algorithms:
        limit = exp.time_limit if known[name].time_limit else None
        rng = planner_rng(exp, task.network, task.draw, task.uavs)
        # one planner per core already (Dask): one search thread each unless configured, so
        # the table stays the same whatever the number of processes
        single = {"workers": 1} if "workers" in known[name].options else {}
        options = {**single, **exp.options.get(name, {})}
        result = plan(inst, name, rng=rng, time_limit=limit, **options)
        rows.append(
            {
                "network": net.name,
                "uavs": task.uavs,
                "draw": task.draw,
                "algorithm": name,
                "kind": net.kind,
                "network_index": task.network,
                "seed": exp.seed,
                "instance_digest": inst.digest,
                **metrics.plan_metrics(result),
            }
        )
    return rows


def plan_tasks(exp: Experiment, done: set[Key]) -> list[Task]:
    """The tasks still to run: every (network, fleet, draw) with a planner not in ``done``."""
    tasks = []
    for j, net in enumerate(exp.networks):
        for k in exp.fleets:
            for i in range(exp.runs):
                todo = tuple(a for a in exp.algorithms if (net.name, k, i, a) not in done)
                if todo:
                    tasks.append(Task(exp, j, k, i, todo))
    return tasks


# -- the output folder -----------------------------------------------------------------------------
def prepare_outdir(outdir: Path, exp: Experiment) -> set[Key]:
    """Create or check ``outdir`` for ``exp`` and return the keys already done there."""
    config, raw = outdir / CONFIG, outdir / RAW
    if outdir.exists() and not outdir.is_dir():
        raise OutdirError(f"{outdir}: exists and is not a folder")
    if config.exists():
        stored = read_json(config)
        if stored != exp.to_dict():
            raise OutdirError(
                f"{outdir} holds results of a different configuration "
                f"({_difference(stored, exp.to_dict())}); use another output folder, "
                "or delete this one to start over"
            )
    elif raw.exists():
        raise OutdirError(f"{outdir} holds a {RAW} but no {CONFIG}: cannot tell what it is")
    outdir.mkdir(parents=True, exist_ok=True)
    if not config.exists():
        write_json_atomic(config, exp.to_dict())
    return read_done(raw)


def _difference(stored: Any, wanted: dict[str, Any]) -> str:
    if not isinstance(stored, dict):
        return f"{CONFIG} is not an object"
    for field in sorted(set(stored) | set(wanted)):
        if stored.get(field) != wanted.get(field):
            return f"{field}: {stored.get(field)!r} there, {wanted.get(field)!r} now"
    return "?"


def _repair(raw: Path) -> None:
    """Drop a half-written last line (left by a hard kill)."""
    with raw.open("rb+") as fh:
        data = fh.read()
        if data and not data.endswith(b"\n"):
            cut = data.rfind(b"\n") + 1
            logger.warning("%s: dropping a half-written last line", raw)
            fh.truncate(cut)


def read_done(raw: Path) -> set[Key]:
    """The keys of the rows in a raw table (empty if there is none)."""
    if not raw.exists():
        return set()
    _repair(raw)
    with raw.open(newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None:
            return set()
        if tuple(header) != COLUMNS:
            raise OutdirError(f"{raw}: unexpected columns (written by another version?)")
        done = set()
        for row in reader:
            key = (row[0], int(row[1]), int(row[2]), row[3])
            done.add(key)
    return done


@contextlib.contextmanager
def raw_writer(raw: Path) -> Iterator[Callable[[Sequence[dict[str, Any]]], None]]:
    """A function appending rows to ``raw`` (header first if new), flushed each call."""
    new = not raw.exists() or raw.stat().st_size == 0
    fh: TextIO
    with raw.open("a", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS, lineterminator="\n")
        if new:
            writer.writeheader()
            fh.flush()

        def append(rows: Sequence[dict[str, Any]]) -> None:
            writer.writerows(rows)
            fh.flush()
            os.fsync(fh.fileno())

        yield append


def sort_raw(raw: Path, exp: Experiment) -> None:
    """Rewrite ``raw`` in experiment order (network, fleet, draw, algorithm), atomically."""
    order_net = {n.name: i for i, n in enumerate(exp.networks)}
    order_alg = {a: i for i, a in enumerate(exp.algorithms)}
    with raw.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))

    def key(row: dict[str, str]) -> tuple[int, int, int, int]:
        return (
            order_net.get(row["network"], len(order_net)),
            int(row["uavs"]),
            int(row["draw"]),
            order_alg.get(row["algorithm"], len(order_alg)),
        )

    rows.sort(key=key)
    tmp = raw.with_name(f".{raw.name}.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(raw)


# -- Dask ------------------------------------------------------------------------------------------
def default_workers() -> int:
    """Cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


@contextlib.contextmanager
def _quiet_dask() -> Iterator[None]:
    """Keep Dask's own INFO messages off the terminal unless swarmsearch logs at DEBUG.

    The level is restored on a normal exit only: after an interrupt or an error, the
    cluster may finish closing later (at interpreter exit), and its chatter would follow
    the command's one line.
    """
    dask_logger = logging.getLogger("distributed")
    old = dask_logger.level
    if not logger.isEnabledFor(logging.DEBUG):
        dask_logger.setLevel(logging.ERROR)
    yield
    dask_logger.setLevel(old)


@contextlib.contextmanager
def _sigint_blocked() -> Iterator[Callable[[], None]]:
    """Block SIGINT while the local workers are spawned; yields ``release()``.

    Ctrl-C reaches every process of the terminal's process group; the workers should
    not die mid-task with tracebacks but be shut down by the scheduler after the main
    process has caught the interrupt. The signal mask is inherited by the threads and
    processes started meanwhile, so the workers never see SIGINT. In this process a
    Ctrl-C pressed during these seconds of start-up stays pending and is raised (as
    :class:`KeyboardInterrupt`) by ``release()`` (or on leaving the block): not lost.
    """
    if threading.current_thread() is not threading.main_thread():
        yield lambda: None
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    released = False

    def release() -> None:
        nonlocal released
        if not released:
            released = True
            signal.pthread_sigmask(signal.SIG_SETMASK, old)

    try:
        yield release
    finally:
        release()


@contextlib.contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A Dask client: on ``scheduler`` if given, else on a local cluster of processes.

    The local cluster has ``workers`` processes (default: the cores) of one thread
    each and no dashboard.
    """
    from dask.distributed import Client, LocalCluster

    with _quiet_dask():
        if scheduler is None:
            with _sigint_blocked() as release:
                cluster = LocalCluster(
                    n_workers=workers or default_workers(),
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=":0",  # any free port: never collide with a running cluster
                    silence_logs=logging.ERROR,
                )
                if signal.SIGINT in signal.sigpending():  # Ctrl-C during the start-up:
                    cluster.close()  # close it while quiet, then raise the interrupt
                release()
            with cluster, Client(cluster) as client:
                yield client
            return

        if workers is not None:
            logger.warning("--workers is ignored with --scheduler: the cluster has its own")
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as err:
            raise SwarmSearchError(f"cannot reach the Dask scheduler {scheduler}: {err}") from None
        with client:
            yield client


def execute(
    client: Any,
    tasks: Iterable[Task],
    on_rows: Callable[[list[dict[str, Any]]], None],
) -> None:
    """Run ``tasks`` on ``client``, passing each task's rows to ``on_rows`` as it finishes.

    On any exception (Ctrl-C included) the outstanding tasks are cancelled and the
    exception goes on.
    """
    from dask.distributed import as_completed

    futures = client.map(run_task, list(tasks), pure=False)
    try:
        for future in as_completed(futures):
            on_rows(future.result())
    except BaseException:
        client.cancel(futures)
        raise


def run_experiment(
    exp: Experiment,
    outdir: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
) -> int:
    """Run what is missing of ``exp`` in ``outdir``; return the number of plans made.

    ``progress``: show a tqdm bar (``None``: only on a terminal).
    """
    from tqdm import tqdm

    done = prepare_outdir(outdir, exp)
    tasks = plan_tasks(exp, done)
    todo = sum(len(t.algorithms) for t in tasks)
    total = exp.n_plans
    logger.info("%s: %d of %d plans done, %d tasks to run", outdir, total - todo, total, len(tasks))
    made = 0
    if tasks:
        bar = tqdm(
            total=total,
            initial=total - todo,
            unit="plan",
            desc=exp.name,
            disable=None if progress is None else not progress,
            dynamic_ncols=True,
        )
        with bar, raw_writer(outdir / RAW) as append:

            def on_rows(rows: list[dict[str, Any]]) -> None:
                nonlocal made
                append(rows)
                made += len(rows)
                bar.update(len(rows))

            try:
                with dask_client(workers, scheduler) as client:
                    execute(client, tasks, on_rows)
            except KeyboardInterrupt:
                raise Interrupted(total - todo + made, total) from None
    sort_raw(outdir / RAW, exp)
    return made


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during a run; ``done`` of ``total`` plans are kept in the raw table."""

    def __init__(self, done: int, total: int) -> None:
        super().__init__(f"{done} of {total} plans done")
        self.done = done
        self.total = total


def load_config(outdir: Path) -> dict[str, Any]:
    """The experiment stored in ``outdir`` (as a dict)."""
    data = read_json(outdir / CONFIG)
    if not isinstance(data, dict):
        raise OutdirError(f"{outdir / CONFIG}: not an experiment configuration")
    return data


def dumps_config(exp: Experiment) -> str:
    """The experiment as indented JSON (for the report)."""
    return json.dumps(exp.to_dict(), indent=2)
