"""The C2 service: missions in memory, saved on every step, a ticker and a stream hub.

One :class:`C2Service` holds every :class:`~swarmsearch.c2.mission.MissionEngine`
behind one lock. :meth:`C2Service.tick` steps every active mission by ``dt`` of
mission time, saves the step (one transaction each) and publishes the live state to
the :class:`Hub`; :meth:`C2Service.run` calls it from a worker thread every ``tick``
seconds of real time with ``dt = elapsed * speedup``. Tests call :meth:`tick`
themselves. At start-up every mission is loaded back from the store; a mission that
was running replans from its checkpoint (reason ``server restarted``).
"""

from __future__ import annotations

import asyncio
import collections
import importlib
import importlib.util
import io
import json
import logging
import math
import multiprocessing
import os
import threading
import time
import uuid
import zipfile
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import Future, ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any

import numpy as np

import swarmsearch
from swarmsearch import generators
from swarmsearch.c2.fleet import make_fleet, restore_fleet
from swarmsearch.c2.mission import (
    MissionEngine,
    MissionStateError,
    ReplanJob,
    ReplanResult,
    compute_replan,
)
from swarmsearch.c2.schemas import Fault, MissionRequest, parse
from swarmsearch.c2.settings import ServerSettings
from swarmsearch.c2.store import Store
from swarmsearch.errors import SwarmSearchError
from swarmsearch.instance import Instance

logger = logging.getLogger("swarmsearch")

_GENERATORS: dict[str, tuple[Callable[..., Instance], tuple[str, ...]]] = {
    "grid": (generators.grid, ("rows", "cols", "width", "height")),
    "random": (generators.random, ("nodes", "width", "height")),
}
_GEN_COMMON = ("n_uavs", "budget_min", "budget_max", "speed", "rng")
#: A GeoJSON area whose estimated grid exceeds the node cap this many times over is
#: refused from its area alone (exclusions may remove part of a grid, never this much).
GEO_SLACK = 4.0


#: Seconds between a planning worker's checks that its server is still there.
PARENT_CHECK_EVERY = 0.5


def exit_with_parent(parent: int) -> None:
    """Initializer of the planning workers: a worker whose server died exits too.

    ``ProcessPoolExecutor``'s workers hold both ends of their call queue, so a server killed
    with SIGKILL (or crashed) never closes it: each worker (a few hundred MB with the
    planners loaded) would block on it for ever, and a restarted server starts new ones. A
    daemon thread watches the parent: once the worker is re-parented, it exits. (The
    standard library has no parent-death hook; Linux's ``prctl`` has one, but only there.)
    """

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_CHECK_EVERY)
        os._exit(0)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def warm_kernels() -> float:
    """Compile (or load from numba's cache) the routing and ``swarm`` kernels, as
    ``swarmsearch warmup`` does; returns the seconds it took. At server start-up, so that
    the first replan does not pay for it inside its time limit (a compile: about a minute
    on a fresh install; a load from the cache: ~0.5 s in every new process)."""
    from swarmsearch import airspace
    from swarmsearch.planners.swarm import warmup

    began = time.perf_counter()
    airspace.warmup()
    warmup()
    return time.perf_counter() - began


#: Seconds a planning worker's warm-up took (None: not warmed, or it failed).
_warm_seconds: float | None = None


def planning_worker(parent: int) -> None:
    """Initializer of the planning workers: exit with the server (:func:`exit_with_parent`),
    then warm the kernels (:func:`warm_kernels`) before the worker takes a replan. A failed
    warm-up is logged and leaves the worker as it was (an initializer that raises would
    break the whole pool: no replan at all)."""
    global _warm_seconds
    exit_with_parent(parent)
    try:
        _warm_seconds = warm_kernels()
    except Exception:
        logger.exception("planning worker: warming the kernels failed")


def warmed() -> float:
    """This worker's warm-up seconds (warming it now if its initializer did not)."""
    return _warm_seconds if _warm_seconds is not None else warm_kernels()


class UnknownMissionError(SwarmSearchError):
    """No mission has that id."""


class NotAvailableError(SwarmSearchError):
    """A feature this installation lacks (e.g. GeoJSON areas without swarmsearch.geo)."""


class LimitError(SwarmSearchError):
    """A request over one of the server's size caps (nodes, UAVs, missions)."""


# -- building missions from requests --------------------------------------------------------------
def instance_from_request(req: MissionRequest, settings: ServerSettings) -> Instance:
    """The instance of a create-mission request: an instance, a generator or GeoJSON.

    Sizes are checked against ``settings`` before anything big is built.
    """
    if req.instance is not None:
        body = req.instance.model_dump(exclude_none=True)
        _cap_nodes(len(body["nodes"]), settings)
        inst = Instance.from_dict(body)
    elif req.generator is not None:
        inst = _generated(req, settings)
    else:
        inst = _from_geojson(req, settings)
    _cap_nodes(inst.n, settings)
    _cap_uavs(inst.n_uavs, settings)
    return inst


def _cap_nodes(n: int, settings: ServerSettings, about: str = "") -> None:
    if n > settings.max_nodes:
        raise LimitError(
            f"the instance has {about}{n} nodes; the server takes {settings.max_nodes}"
        )


def _cap_uavs(n: int, settings: ServerSettings) -> None:
    if n > settings.max_uavs:
        raise LimitError(f"the mission has {n} UAVs; the server takes {settings.max_uavs}")


def _generated(req: MissionRequest, settings: ServerSettings) -> Instance:
    func, own = _GENERATORS[str(req.generator)]
    params = {k: getattr(req, k) for k in (*own, *_GEN_COMMON) if getattr(req, k) is not None}
    size = params.get("rows", 1) * params.get("cols", 1) * params.get("nodes", 1)
    _cap_nodes(size, settings)
    _cap_uavs(params.get("n_uavs", 1), settings)
    params.setdefault("rng", 0)
    return func(**params)


def _from_geojson(req: MissionRequest, settings: ServerSettings) -> Instance:
    """A waypoint grid over a GeoJSON area, via :func:`swarmsearch.geo.area_instance`."""
    if importlib.util.find_spec("swarmsearch.geo") is None:
        raise NotAvailableError(
            "GeoJSON areas are not available: this installation has no swarmsearch.geo; "
            "send an 'instance' or a 'generator' instead"
        )
    try:
        geo = importlib.import_module("swarmsearch.geo")
        from pyproj import Geod
    except ImportError as err:
        raise NotAvailableError(f"GeoJSON areas are not available ({err})") from None
    assert req.launch is not None and req.budgets is not None and req.spacing is not None
    _cap_uavs(len(req.budgets), settings)
    area = geo.parse_area(req.geojson, "geojson")
    # Estimate the grid from the geodesic area first: building (or even counting) the grid
    # of a huge area at a fine spacing costs minutes of CPU before it could be refused.
    # The planar lon/lat estimate catches what the geodesic one cannot (a ring along the
    # antimeridian has no geodesic area); the larger of the two is kept.
    m2 = abs(Geod(ellps="WGS84").geometry_area_perimeter(area)[0])
    lat = math.radians(area.centroid.y)
    m2 = max(m2, area.area * 111_320.0**2 * max(math.cos(lat), 0.01))
    estimate = m2 / req.spacing**2
    if estimate > GEO_SLACK * settings.max_nodes:
        better = math.ceil(math.sqrt(m2 / settings.max_nodes))
        raise LimitError(
            f"spacing {req.spacing:g} m would make about {estimate:.3g} waypoints over "
            f"{m2 / 1e6:.4g} km², the server takes {settings.max_nodes}; "
            f"use a spacing of at least {better} m"
        )
    options = {k: getattr(req, k) for k in ("altitude", "speed") if getattr(req, k) is not None}
    excl = req.exclusions
    exclusions = None if excl is None else geo.parse_area(excl, "exclusions")
    inst: Instance = geo.area_instance(
        area,
        (float(req.launch[0]), float(req.launch[1])),
        req.budgets,
        spacing=float(req.spacing),
        exclusions=exclusions,
        max_waypoints=settings.max_nodes,
        name=req.name,
        **options,
    )
    return inst


def lonlat_of(instance: Instance) -> Callable[[float, float], tuple[float, float]] | None:
    """A function from local metres to (lon, lat) for geographic instances, else None."""
    if instance.frame is None or importlib.util.find_spec("swarmsearch.geo") is None:
        return None
    try:
        frame = importlib.import_module("swarmsearch.geo").frame_of(instance)
    except (ImportError, SwarmSearchError):
        return None

    def convert(x: float, y: float) -> tuple[float, float]:
        lon, lat = frame.to_lonlat(np.array([[x, y]]))[0]
        return float(lon), float(lat)

    return convert


#: Queued in place of the messages a slow subscriber missed.
LAG = ""


class Subscriber:
    """One stream client: a bounded queue and how many messages it missed since last told."""

    def __init__(self, maxsize: int) -> None:
        self.queue: asyncio.Queue[str] = asyncio.Queue(maxsize)
        self.lagged = 0


class Hub:
    """Fan-out of stream messages, each with a server timestamp and a sequence number.

    Every message of a mission gets the next ``seq`` of that mission and ``ts`` (server
    time, Unix seconds). The last ``replay`` messages are kept for clients resuming
    after a sequence number. A client whose queue (``maxsize``) is full is not fed
    stale messages: its queue is emptied, the messages it missed are counted in
    :attr:`dropped`, and its sender gives it a ``lag`` notice and a fresh snapshot.
    """

    def __init__(self, maxsize: int = 64, replay: int = 512) -> None:
        self.maxsize = maxsize
        self.replay = replay
        self.loop: asyncio.AbstractEventLoop | None = None
        self.subs: dict[str, set[Subscriber]] = {}
        self.seq: dict[str, int] = {}
        self.recent: dict[str, collections.deque[tuple[int, str]]] = {}
        self.dropped = 0
        self.delivered = 0
        self.lag_notices = 0
        self.slow_closed = 0
        self._lock = threading.Lock()

    def subscribe(self, mid: str) -> Subscriber:
        """A new subscriber of mission ``mid`` (call from the event loop)."""
        self.loop = asyncio.get_running_loop()
        sub = Subscriber(self.maxsize)
        self.subs.setdefault(mid, set()).add(sub)
        return sub

    def unsubscribe(self, mid: str, sub: Subscriber) -> None:
        self.subs.get(mid, set()).discard(sub)

    def stamp(self, mid: str, message: Mapping[str, Any]) -> str:
        """``message`` as JSON with the current sequence number (a snapshot, not a new one)."""
        return json.dumps({**message, "seq": self.seq.get(mid, 0), "ts": round(time.time(), 3)})

    def publish(self, mid: str, message: Mapping[str, Any]) -> None:
        """Number, keep and send ``message`` to every subscriber of ``mid``; any thread."""
        with self._lock:
            seq = self.seq.get(mid, 0) + 1
            self.seq[mid] = seq
            text = json.dumps({**message, "seq": seq, "ts": round(time.time(), 3)})
            kept = self.recent.setdefault(mid, collections.deque(maxlen=self.replay))
            kept.append((seq, text))
            if self.loop is None or not self.subs.get(mid):
                return
            try:
                self.loop.call_soon_threadsafe(self._fanout, mid, text)
            except RuntimeError:  # the loop is closed: the server is stopping
                pass

    def since(self, mid: str, after: int) -> list[str] | None:
        """Messages after sequence ``after`` (oldest first), or None if some are gone."""
        with self._lock:
            kept = list(self.recent.get(mid, ()))
            last = self.seq.get(mid, 0)
        if after > last:
            return None
        if after == last:
            return []
        if not kept or kept[0][0] > after + 1:
            return None
        return [text for seq, text in kept if seq > after]

    def _fanout(self, mid: str, text: str) -> None:
        for sub in list(self.subs.get(mid, ())):
            if sub.queue.full():
                missed = 1  # this message, and every one still queued
                while not sub.queue.empty():
                    missed += sub.queue.get_nowait() != LAG
                sub.lagged += missed
                self.dropped += missed
                sub.queue.put_nowait(LAG)  # the sender sends a lag notice and a snapshot
            else:
                sub.queue.put_nowait(text)


class C2Service:
    """Every mission of one server (see the module docstring).

    Parameters
    ----------
    store
        The database (this server holds its writer lock).
    speedup
        Mission seconds per real second for simulated fleets (real fleets follow the
        wall clock).
    tick
        Real seconds between engine steps.
    settings
        Size caps, failure handling and stream limits.
    background
        Plan in worker threads (a running server). ``False`` plans inline, at once,
        through the same snapshot-plan-apply path (tests stepping by hand).
    """

    def __init__(
        self,
        store: Store,
        speedup: float = 1.0,
        tick: float = 0.1,
        settings: ServerSettings | None = None,
        background: bool = True,
    ) -> None:
        if not speedup > 0 or not tick > 0 or not math.isfinite(speedup * tick):
            raise SwarmSearchError("speedup and tick must be positive")
        self.store = store
        self.settings = settings or ServerSettings()
        self.speedup = float(speedup)
        self.tick_seconds = float(tick)
        #: Guards the mission table only; each mission has its own lock (:attr:`locks`).
        self.lock = threading.RLock()
        self.locks: dict[str, threading.RLock] = {}
        self.missions: dict[str, MissionEngine] = {}
        self._saved_uavs: dict[str, int] = {}
        self._last_real: dict[str, float] = {}
        self.hub = Hub(self.settings.stream_queue, self.settings.stream_replay)
        self.background = background
        self._pool = ThreadPoolExecutor(self.settings.plan_workers, "swarmsearch-plan")
        self._procs: ProcessPoolExecutor | None = None
        self._jobs: dict[str, Future[bool]] = {}
        self.ticks = 0
        self.tick_time = 0.0
        self.failed_steps = 0
        self._stop = False
        self._load()

    # -- missions ------------------------------------------------------------------------------
    def _adopt(self, engine: MissionEngine) -> None:
        engine.defer_replans = True
        self.locks[engine.id] = threading.RLock()
        self.missions[engine.id] = engine

    def _load(self) -> None:
        for row in self.store.missions():
            inst = Instance.from_dict(row["instance"])
            cp = row["checkpoint"]
            fleet = restore_fleet(row["fleet_kind"], inst, cp["fleet"])
            engine = MissionEngine(row["id"], inst, fleet, name=row["name"], **row["settings"])
            engine.restore(cp, self.store.visited(row["id"]))
            engine.lonlat = lonlat_of(inst)
            self._saved_uavs[engine.id] = inst.n_uavs
            if engine.state == "running":
                engine.replan("server restarted")  # at once: nothing ticks yet
                self._save(engine)
            self._adopt(engine)
            logger.info("loaded mission %s (%s)", engine.id, engine.state)

    def create(self, body: Mapping[str, Any] | MissionRequest) -> MissionEngine:
        """Create (and optionally start) a mission; nothing is stored if it fails."""
        req: MissionRequest = parse(MissionRequest, body)
        if len(req.name) > self.settings.max_name:
            raise LimitError(f"name: at most {self.settings.max_name} characters")
        if len(self.missions) >= self.settings.max_missions:
            raise LimitError(f"the server keeps at most {self.settings.max_missions} missions")
        planners = swarmsearch.available_planners()
        if req.planner not in planners:
            names = ", ".join(planners)
            raise SwarmSearchError(f"planner: unknown {req.planner!r} (choose from: {names})")
        settings = req.settings()
        inst = instance_from_request(req, self.settings)
        if req.fleet == "mavlink":
            options = {} if req.mavlink is None else req.mavlink.model_dump(exclude_none=True)
        else:
            options = {} if req.sim is None else req.sim.model_dump()
        fleet = make_fleet(req.fleet, inst, options)
        try:
            mid = uuid.uuid4().hex[:12]
            engine = MissionEngine(mid, inst, fleet, name=req.name, **settings)
            engine.lonlat = lonlat_of(inst)
            # up to plan_workers plans at once: each takes its share of the cores
            engine.initial_plan(processes=self.settings.plan_workers)
            if req.start:
                engine.start()
            with self.lock:
                self.store.create(engine, settings, engine.take_outbox())
                self._saved_uavs[mid] = inst.n_uavs
                self._adopt(engine)
        except BaseException:
            _release(fleet)
            raise
        return engine

    def get(self, mid: str) -> MissionEngine:
        try:
            return self.missions[mid]
        except KeyError:
            raise UnknownMissionError(f"no mission {mid!r}") from None

    @contextmanager
    def reading(self, mid: str) -> Iterator[MissionEngine]:
        """Hold one mission's lock (not the others') while reading it."""
        engine = self.get(mid)
        with self.locks[mid]:
            yield engine

    def state(self, mid: str) -> dict[str, Any]:
        """The live state of one mission."""
        with self.reading(mid) as engine:
            return engine.state_message()

    def states(self) -> list[dict[str, Any]]:
        with self.lock:
            mids = list(self.missions)
        return [self.state(mid) for mid in mids]

    @contextmanager
    def changing(self, mid: str) -> Iterator[MissionEngine]:
        """Lock one mission, hand it out, then save what the change did and plan if asked."""
        with self.reading(mid) as engine:
            yield engine
            self._save(engine)
            self._maybe_plan(engine)

    def command(self, mid: str, action: str, uav: int | None = None) -> dict[str, Any]:
        """start, pause, resume, abort or rtl (one UAV, counted from 0 here, or all)."""
        with self.changing(mid) as engine:
            if action == "rtl":
                engine.rtl(uav)
            else:
                getattr(engine, action)()
            return engine.state_message()

    def inject(self, mid: str, fault: Mapping[str, Any] | Fault) -> dict[str, Any]:
        """A simulator fault (UAVs counted from 1, as in the API); returns it as done."""
        req: Fault = parse(Fault, fault)
        raw = req.model_dump(exclude_none=True)
        if "uav" in raw:
            raw["uav"] -= 1
        with self.changing(mid) as engine:
            if req.kind == "join":
                _cap_uavs(len(engine.tracks) + 1, self.settings)
            done = engine.inject(raw)
        if done.get("uav") is not None:
            done = {**done, "uav": done["uav"] + 1}
        return done

    def replan(self, mid: str, reason: str = "operator", wait: float = 600.0) -> dict[str, Any]:
        """Replan a running mission now and wait (without any lock) for the new plan."""
        with self.changing(mid) as engine:
            if engine.state != "running":
                raise MissionStateError(f"cannot replan mission {mid}: it is {engine.state}")
            engine.replan(reason)
            self._maybe_plan(engine)
            job = self._jobs.get(mid)
        if job is not None:
            try:
                job.result(wait)
            except Exception:  # reported as a failure of the mission already
                pass
        return self.state(mid)

    def export(self, mid: str, fmt: str, version: int | None = None) -> tuple[str, bytes]:
        """Mission files of plan ``version`` (default the latest) as ``(zip name, zip bytes)``.

        UAV k's tour is its start, the plan's remaining route for it and the source (a
        UAV without a route stays home), so after a replan the files fly what is left.
        """
        from swarmsearch.export import FORMATS, render  # needs shapely/pyproj
        from swarmsearch.plan import Plan

        if fmt not in FORMATS:
            raise SwarmSearchError(f"unknown export format {fmt!r} (known: {', '.join(FORMATS)})")
        with self.reading(mid) as engine:
            inst, latest = engine.instance, engine.version
        version = latest if version is None else version
        found = self.store.plans(mid, version)
        if not found:
            raise UnknownMissionError(f"mission {mid} has no plan version {version}")
        routes = found[0]["routes"]
        tours = []
        for k in range(inst.n_uavs):
            route = [int(v) for v in routes.get(str(k), [])]
            if route and route[-1] != inst.source:
                route.append(inst.source)
            tours.append([inst.starts[k], *(route or [inst.source])])
        plan = Plan(inst, tours, algorithm=engine.planner)
        stem = f"mission-{mid}-v{version}"
        files = render(plan, fmt, stem)
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
            for fname, data in sorted(files.items()):
                zf.writestr(fname, data)
        return f"{stem}-{fmt}.zip", buf.getvalue()

    def _save(self, engine: MissionEngine) -> None:
        """Save what the engine did, then stream it; on failure keep it for the next save."""
        out = engine.take_outbox()
        changed = self._saved_uavs.get(engine.id) != engine.instance.n_uavs
        try:
            self.store.save(engine, out, instance_changed=changed)
        except Exception:
            later = engine.outbox
            for field in ("visits", "events", "plans", "telemetry"):
                getattr(out, field).extend(getattr(later, field))
            engine.outbox = out
            raise
        self._saved_uavs[engine.id] = engine.instance.n_uavs
        for e in out.events:
            self.hub.publish(engine.id, event_message(engine.id, e))
        self.hub.publish(engine.id, engine.state_message())

    # -- planning outside the locks ------------------------------------------------------------
    def _maybe_plan(self, engine: MissionEngine) -> None:
        """Start the replan a mission asked for (its lock held), unless one is under way."""
        if not engine.wants_replan or engine.id in self._jobs:
            return
        if engine.state != "running":
            engine.pending = []
            return
        spec = swarmsearch.available_planners()[engine.planner]
        lag = (engine.replan_time_limit if spec.time_limit else 1.0) * self._rate(engine)
        job = engine.prepare_replan(lag if self.background else 0.0)
        if job is None:
            return
        if not self.background:
            self._apply(engine, job, compute_replan(job, self.settings.plan_workers))
            return
        engine.planning = True
        self._jobs[engine.id] = self._pool.submit(self._plan_and_apply, engine, job)

    def _plan_and_apply(self, engine: MissionEngine, job: ReplanJob) -> bool:
        """Worker thread: plan with no lock held, then apply under the mission's lock."""
        try:
            result = self._compute(job)
            error = None
        except Exception as err:  # a planner bug: the mission degrades, it does not stop
            result, error = None, err
        with self.locks[engine.id]:
            engine.planning = False
            self._jobs.pop(engine.id, None)
            if result is None:
                engine.pending.append(job.reason)  # retried on the next tick
                self._failed(engine, "replan", error)
                return False
            applied = self._apply(engine, job, result)
            self._maybe_plan(engine)  # a stale plan asked again
            return applied

    def _compute(self, job: ReplanJob) -> ReplanResult:
        """Run the planner: in a worker process (``plan_in="process"``) or right here."""
        if self.settings.plan_in == "thread":
            return compute_replan(job, self.settings.plan_workers)
        procs = self._plan_processes()
        try:
            return procs.submit(compute_replan, job, self.settings.plan_workers).result()
        except BrokenProcessPool:
            # a worker died (killed, out of memory, a crash in a library): this replan
            # fails loudly, and the next one gets a fresh pool instead of the broken one
            with self.lock:
                if self._procs is procs:
                    self._procs = None
            procs.shutdown(wait=False, cancel_futures=True)
            raise

    def _plan_processes(self) -> ProcessPoolExecutor:
        """The planning workers' pool (``plan_in="process"``), started on first use (by
        :meth:`warm_up` at server start-up, or by a replan after a broken pool)."""
        with self.lock:
            if self._procs is None:
                ctx = multiprocessing.get_context("spawn")  # no fork of a threaded server
                self._procs = ProcessPoolExecutor(
                    self.settings.plan_workers,
                    mp_context=ctx,
                    initializer=planning_worker,
                    initargs=(os.getpid(),),
                )
            return self._procs

    def warm_up(self) -> list[Future[float]]:
        """Warm the planners' kernels in the background where replans will run: each
        planning worker process warms itself as it starts (:func:`planning_worker`; these
        jobs start them), or one planning thread warms this process. Returns the jobs'
        futures (seconds each); a failure is logged, and the replans then compile as
        they go."""
        if self.settings.plan_in == "thread":
            jobs = [self._pool.submit(warm_kernels)]
        else:
            procs = self._plan_processes()
            jobs = [procs.submit(warmed) for _ in range(self.settings.plan_workers)]

        def told(job: Future[float]) -> None:
            if job.cancelled():
                return
            err = job.exception()
            if err is not None:
                logger.error("warming the planners' kernels failed: %s", err, exc_info=err)
            else:
                logger.info("planners' kernels ready (%.1f s)", job.result())

        for job in jobs:
            job.add_done_callback(told)
        return jobs

    def _apply(self, engine: MissionEngine, job: ReplanJob, result: ReplanResult) -> bool:
        try:
            applied = engine.apply_replan(job, result)
            self._save(engine)
        except Exception as err:
            self._failed(engine, "replan", err)
            return False
        return applied

    # -- failures ------------------------------------------------------------------------------
    def _failed(self, engine: MissionEngine, what: str, err: BaseException | None) -> None:
        """A failed step or replan: degraded state, a critical event, a safe action after N."""
        self.failed_steps += 1
        engine.failures += 1
        line = f"{what} failed: {type(err).__name__}: {err}"[:500]
        engine.last_error = line
        if engine.failures == 1:
            logger.error("mission %s: %s", engine.id, line, exc_info=err)
            engine._event("step_failed", None, f"mission degraded: {line}; retrying")
        else:
            logger.error("mission %s: %s (%d in a row)", engine.id, line, engine.failures)
        if engine.failures == self.settings.fail_limit:
            action = self.settings.safe_action
            why = f"{engine.failures} failed steps in a row ({line})"
            engine.safe_action(action, why)
        try:
            self._save(engine)
        except Exception:  # the store itself is failing: still tell the stream
            for e in engine.outbox.events:
                if e.get("level") == "critical" and not e.get("streamed"):
                    e["streamed"] = True
                    self.hub.publish(engine.id, event_message(engine.id, e))
            self.hub.publish(engine.id, engine.state_message())

    def _recovered(self, engine: MissionEngine) -> None:
        n, engine.failures, engine.last_error = engine.failures, 0, None
        engine._event("recovered", None, f"mission recovered after {n} failed step(s)")
        if engine.state == "running":
            engine.replan("recovered")

    # -- time ----------------------------------------------------------------------------------
    def _rate(self, engine: MissionEngine) -> float:
        """Mission seconds per real second: the speedup for simulators, 1 for real fleets."""
        return self.speedup if getattr(engine.fleet, "kind", "sim") == "sim" else 1.0

    def tick(self, dt: float) -> None:
        """Step every active mission by ``dt`` s of mission time (real fleets: wall clock)."""
        now = time.monotonic()
        with self.lock:
            engines = list(self.missions.values())
        for engine in engines:
            last = self._last_real.get(engine.id, now - dt / self.speedup)
            self._last_real[engine.id] = now
            if not engine.active:
                continue
            real = self.background and getattr(engine.fleet, "kind", "sim") != "sim"
            step = now - last if real else dt
            self._step(engine, step)
        self.ticks += 1

    def _step(self, engine: MissionEngine, dt: float) -> None:
        with self.locks[engine.id]:
            try:
                engine.step(dt)
                if engine.failures:
                    self._recovered(engine)
                self._save(engine)
            except Exception as err:  # one broken mission must not stop the others
                self._failed(engine, "step", err)
                return
            self._maybe_plan(engine)
            if not engine.active:
                _release(engine.fleet)  # a finished mission frees its links

    async def run(self) -> None:
        """Tick every ``tick`` seconds of real time until :meth:`stop`."""
        loop = asyncio.get_running_loop()
        self.hub.loop = loop
        last = loop.time()
        while not self._stop:
            await asyncio.sleep(max(0.0, last + self.tick_seconds - loop.time()))
            now = loop.time()
            elapsed, last = min(now - last, 1.0), now
            began = time.perf_counter()
            try:
                await asyncio.to_thread(self.tick, elapsed * self.speedup)
            except Exception:  # e.g. the database is unreachable: keep ticking, say so
                logger.exception("engine tick failed")
            self.tick_time = time.perf_counter() - began

    def stop(self) -> None:
        """Stop ticking (:meth:`run` returns)."""
        self._stop = True

    def close(self) -> None:
        """Stop ticking and planning (replans under way are abandoned)."""
        self._stop = True
        self._pool.shutdown(wait=False, cancel_futures=True)
        if self._procs is not None:
            self._procs.shutdown(wait=False, cancel_futures=True)

    def stats(self) -> dict[str, Any]:
        with self.lock:
            engines = list(self.missions.values())
        return {
            "missions": len(engines),
            "active": sum(e.active for e in engines),
            "degraded": sum(e.failures > 0 for e in engines),
            "replanning": len(self._jobs),
            "ticks": self.ticks,
            "failed_steps": self.failed_steps,
            "last_tick_seconds": self.tick_time,
            "subscribers": sum(len(s) for s in self.hub.subs.values()),
            "stream_delivered": self.hub.delivered,
            "stream_dropped": self.hub.dropped,
            "stream_lag_notices": self.hub.lag_notices,
            "stream_slow_closed": self.hub.slow_closed,
            "speedup": self.speedup,
        }


def event_message(mid: str, event: Mapping[str, Any]) -> dict[str, Any]:
    """An engine event as the stream and the API show it (UAVs counted from 1)."""
    out: dict[str, Any] = {"type": "event", "mission": mid}
    out |= {k: v for k, v in event.items() if k != "streamed"}
    if out.get("uav") is not None:
        out["uav"] += 1
    return out


def _release(fleet: Any) -> None:
    """Close a fleet backend that holds resources (real vehicles: ports and threads)."""
    close = getattr(fleet, "close", None)
    if close is not None:
        try:
            close()
        except Exception:
            logger.exception("closing the fleet failed")
