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
import importlib
import importlib.util
import io
import json
import logging
import threading
import time
import uuid
import zipfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from typing import Any

import numpy as np

import swarmsearch
from swarmsearch import generators
from swarmsearch.c2.fleet import make_fleet, restore_fleet
from swarmsearch.c2.mission import MissionEngine, MissionStateError
from swarmsearch.c2.store import Store
from swarmsearch.errors import SwarmSearchError
from swarmsearch.instance import Instance

logger = logging.getLogger("swarmsearch")

#: Largest instance the server accepts (it replans it many times per mission).
MAX_NODES = 5000
SETTINGS = (
    "planner",
    "reserve",
    "replan_every",
    "seed",
    "lost_after",
    "telemetry_every",
    "replan_time_limit",
)
_SOURCES = ("instance", "generator", "geojson")
_KNOWN = (*_SOURCES, *SETTINGS, "name", "fleet", "sim", "mavlink", "start")
_GENERATORS: dict[str, tuple[Callable[..., Instance], tuple[str, ...]]] = {
    "grid": (generators.grid, ("rows", "cols", "width", "height")),
    "random": (generators.random, ("nodes", "width", "height")),
}
_GEN_COMMON = ("n_uavs", "budget_min", "budget_max", "speed", "rng")
_GEO_FIELDS = ("launch", "budgets", "spacing", "altitude", "speed", "exclusions")


class UnknownMissionError(SwarmSearchError):
    """No mission has that id."""


class NotAvailableError(SwarmSearchError):
    """A feature this installation lacks (e.g. GeoJSON areas without swarmsearch.geo)."""


# -- building missions from requests --------------------------------------------------------------
def instance_from_request(body: Mapping[str, Any]) -> Instance:
    """The instance of a create-mission request: an instance, a generator or GeoJSON."""
    given = [k for k in _SOURCES if k in body]
    if len(given) != 1:
        raise SwarmSearchError(
            "give exactly one of 'instance' (the instance file format), 'generator' "
            '(e.g. {"generator": "grid", "rows": 8, ...}) or \'geojson\' (an area)'
        )
    if given[0] == "instance":
        inst = Instance.from_dict(body["instance"])
    elif given[0] == "generator":
        inst = _generated(body)
    else:
        inst = _from_geojson(body["geojson"], body)
    if inst.n > MAX_NODES:
        raise SwarmSearchError(f"the instance has {inst.n} nodes; the server takes {MAX_NODES}")
    return inst


def _generated(body: Mapping[str, Any]) -> Instance:
    kind = body["generator"]
    if not isinstance(kind, str) or kind not in _GENERATORS:
        raise SwarmSearchError(f"generator: unknown {kind!r} (choose from: grid, random)")
    func, own = _GENERATORS[kind]
    params = {k: body[k] for k in (*own, *_GEN_COMMON) if k in body}
    unknown = sorted(set(body) - set(_KNOWN) - set(own) - set(_GEN_COMMON))
    if unknown:
        allowed = ", ".join((*own, *_GEN_COMMON))
        raise SwarmSearchError(f"generator {kind}: unknown field {unknown[0]!r} ({allowed})")
    for key, value in params.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SwarmSearchError(f"generator {kind}: {key} must be a number, got {value!r}")
        if key in ("rows", "cols", "nodes", "n_uavs", "rng") and value != int(value):
            raise SwarmSearchError(f"generator {kind}: {key} must be an integer, got {value!r}")
    for key in ("rows", "cols", "nodes", "n_uavs", "rng"):
        if key in params:
            params[key] = int(params[key])
    size = params.get("rows", 1) * params.get("cols", 1) * params.get("nodes", 1)
    if size > MAX_NODES:
        raise SwarmSearchError(f"generator {kind}: {size} nodes; the server takes {MAX_NODES}")
    params.setdefault("rng", 0)
    return func(**params)


def _from_geojson(area: Any, body: Mapping[str, Any]) -> Instance:
    """A waypoint grid over a GeoJSON area, via :func:`swarmsearch.geo.area_instance`."""
    if importlib.util.find_spec("swarmsearch.geo") is None:
        raise NotAvailableError(
            "GeoJSON areas are not available: this installation has no swarmsearch.geo; "
            "send an 'instance' or a 'generator' instead"
        )
    try:
        geo = importlib.import_module("swarmsearch.geo")
    except ImportError as err:
        raise NotAvailableError(f"GeoJSON areas are not available ({err})") from None
    unknown = sorted(set(body) - set(_KNOWN) - set(_GEO_FIELDS))
    if unknown:
        raise SwarmSearchError(f"geojson: unknown field {unknown[0]!r} ({', '.join(_GEO_FIELDS)})")
    for key in ("launch", "budgets", "spacing"):
        if key not in body:
            raise SwarmSearchError(f"geojson: {key!r} is needed ({', '.join(_GEO_FIELDS)})")
    launch = body["launch"]
    if (
        not isinstance(launch, list)
        or len(launch) != 2
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in launch)
    ):
        raise SwarmSearchError("launch: must be [lat, lon] in degrees")
    options = {k: body[k] for k in ("altitude", "speed") if k in body}
    for key, value in [("spacing", body["spacing"]), *options.items()]:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SwarmSearchError(f"{key}: must be a number, got {value!r}")
    excl = body.get("exclusions")
    exclusions = None if excl is None else geo.parse_area(excl, "exclusions")
    inst: Instance = geo.area_instance(
        geo.parse_area(area, "geojson"),
        (float(launch[0]), float(launch[1])),
        body["budgets"],
        spacing=float(body["spacing"]),
        exclusions=exclusions,
        max_waypoints=MAX_NODES,
        name=str(body.get("name", "")),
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


def settings_from_request(body: Mapping[str, Any]) -> dict[str, Any]:
    """Engine settings of a create-mission request, checked (defaults filled in)."""
    unknown = [k for k in body if k not in _KNOWN]
    if "generator" not in body and "geojson" not in body and unknown:
        raise SwarmSearchError(f"unknown field {unknown[0]!r} (known: {', '.join(_KNOWN)})")
    out: dict[str, Any] = {
        "planner": "dp",
        "reserve": 0.1,
        "replan_every": 30.0,
        "seed": 0,
        "lost_after": 5.0,
        "telemetry_every": 1.0,
        "replan_time_limit": 2.0,
    }
    for key in SETTINGS:
        if key in body:
            out[key] = body[key]
    if (
        not isinstance(out["planner"], str)
        or out["planner"] not in swarmsearch.available_planners()
    ):
        names = ", ".join(swarmsearch.available_planners())
        raise SwarmSearchError(f"planner: unknown {out['planner']!r} (choose from: {names})")
    for key in SETTINGS[1:]:
        value = out[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SwarmSearchError(f"{key}: must be a number, got {value!r}")
    if not 0 <= out["reserve"] < 1:
        raise SwarmSearchError(f"reserve: must be in [0, 1), got {out['reserve']}")
    out["seed"] = int(out["seed"])
    return out


class Hub:
    """Fan-out of stream messages to WebSocket subscribers, dropping the oldest if slow."""

    def __init__(self, maxsize: int = 64) -> None:
        self.maxsize = maxsize
        self.loop: asyncio.AbstractEventLoop | None = None
        self.subs: dict[str, set[asyncio.Queue[str]]] = {}
        self.dropped = 0
        self.delivered = 0

    def subscribe(self, mid: str) -> asyncio.Queue[str]:
        """A new queue of messages for mission ``mid`` (call from the event loop)."""
        self.loop = asyncio.get_running_loop()
        q: asyncio.Queue[str] = asyncio.Queue(self.maxsize)
        self.subs.setdefault(mid, set()).add(q)
        return q

    def unsubscribe(self, mid: str, q: asyncio.Queue[str]) -> None:
        self.subs.get(mid, set()).discard(q)

    def publish(self, mid: str, text: str) -> None:
        """Send ``text`` to every subscriber of ``mid``; safe from any thread."""
        if self.loop is None or not self.subs.get(mid):
            return
        try:
            self.loop.call_soon_threadsafe(self._fanout, mid, text)
        except RuntimeError:  # the loop is closed: the server is stopping
            pass

    def _fanout(self, mid: str, text: str) -> None:
        for q in list(self.subs.get(mid, ())):
            if q.full():
                q.get_nowait()
                self.dropped += 1
            q.put_nowait(text)


class C2Service:
    """Every mission of one server (see the module docstring)."""

    def __init__(self, store: Store, speedup: float = 1.0, tick: float = 0.1) -> None:
        if not speedup > 0 or not tick > 0:
            raise SwarmSearchError("speedup and tick must be positive")
        self.store = store
        self.speedup = float(speedup)
        self.tick_seconds = float(tick)
        self.lock = threading.RLock()
        self.missions: dict[str, MissionEngine] = {}
        self._saved_uavs: dict[str, int] = {}
        self.hub = Hub()
        self.ticks = 0
        self.tick_time = 0.0
        self._stop = False
        self._load()

    # -- missions ------------------------------------------------------------------------------
    def _load(self) -> None:
        for row in self.store.missions():
            inst = Instance.from_dict(row["instance"])
            cp = row["checkpoint"]
            fleet = restore_fleet(row["fleet_kind"], inst, cp["fleet"])
            engine = MissionEngine(row["id"], inst, fleet, name=row["name"], **row["settings"])
            engine.restore(cp, self.store.visited(row["id"]))
            engine.lonlat = lonlat_of(inst)
            self.missions[engine.id] = engine
            self._saved_uavs[engine.id] = inst.n_uavs
            if engine.state == "running":
                engine.replan("server restarted")
                self._save(engine)
            logger.info("loaded mission %s (%s)", engine.id, engine.state)

    def create(self, body: Mapping[str, Any]) -> MissionEngine:
        """Create (and optionally start) a mission; nothing is stored if it fails."""
        if not isinstance(body, Mapping):
            raise SwarmSearchError("the request body must be a JSON object")
        settings = settings_from_request(body)
        inst = instance_from_request(body)
        fleet_kind = body.get("fleet", "sim")
        field = "mavlink" if fleet_kind == "mavlink" else "sim"
        options = body.get(field, {})
        if not isinstance(options, Mapping):
            raise SwarmSearchError(f"{field}: must be an object")
        name = body.get("name", "")
        if not isinstance(name, str):
            raise SwarmSearchError("name: must be a string")
        fleet = make_fleet(fleet_kind, inst, options)
        try:
            mid = uuid.uuid4().hex[:12]
            engine = MissionEngine(mid, inst, fleet, name=name, **settings)
            engine.lonlat = lonlat_of(inst)
            engine.initial_plan()
            if body.get("start", False):
                engine.start()
            with self.lock:
                self.store.create(engine, settings, engine.take_outbox())
                self.missions[mid] = engine
                self._saved_uavs[mid] = inst.n_uavs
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
    def changing(self, mid: str) -> Iterator[MissionEngine]:
        """Lock, hand out the mission, then save what the change did."""
        with self.lock:
            engine = self.get(mid)
            yield engine
            self._save(engine)

    def command(self, mid: str, action: str, uav: int | None = None) -> dict[str, Any]:
        """start, pause, resume, abort or rtl (one UAV or all)."""
        with self.changing(mid) as engine:
            if action == "rtl":
                engine.rtl(uav)
            else:
                getattr(engine, action)()
            return engine.state_message()

    def inject(self, mid: str, fault: Mapping[str, Any]) -> dict[str, Any]:
        with self.changing(mid) as engine:
            return engine.inject(fault)

    def replan(self, mid: str, reason: str = "operator") -> dict[str, Any]:
        """Replan a running mission now (the same path as every other replan)."""
        with self.changing(mid) as engine:
            if engine.state != "running":
                raise MissionStateError(f"cannot replan mission {mid}: it is {engine.state}")
            engine.replan(reason)
            return engine.state_message()

    def export(self, mid: str, fmt: str, version: int | None = None) -> tuple[str, bytes]:
        """Mission files of plan ``version`` (default the latest) as ``(zip name, zip bytes)``.

        UAV k's tour is its start, the plan's remaining route for it and the source (a
        UAV without a route stays home), so after a replan the files fly what is left.
        """
        from swarmsearch.export import FORMATS, render  # needs shapely/pyproj
        from swarmsearch.plan import Plan

        if fmt not in FORMATS:
            raise SwarmSearchError(f"unknown export format {fmt!r} (known: {', '.join(FORMATS)})")
        with self.lock:
            engine = self.get(mid)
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
        """Save what the engine did; on failure keep it to save with the next step."""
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
            self.hub.publish(engine.id, json.dumps({"type": "event", "mission": engine.id, **e}))
        self.hub.publish(engine.id, json.dumps(engine.state_message()))

    # -- time ----------------------------------------------------------------------------------
    def tick(self, dt: float) -> None:
        """Step every active mission by ``dt`` seconds of mission time and save it."""
        with self.lock:
            for engine in list(self.missions.values()):
                if not engine.active:
                    continue
                try:
                    engine.step(dt)
                    self._save(engine)
                except Exception:  # one broken mission must not stop the others
                    logger.exception("mission %s: step failed", engine.id)
                    continue
                if not engine.active:
                    _release(engine.fleet)  # a finished mission frees its links
            self.ticks += 1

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
        self._stop = True

    def stats(self) -> dict[str, Any]:
        return {
            "missions": len(self.missions),
            "active": sum(e.active for e in self.missions.values()),
            "ticks": self.ticks,
            "last_tick_seconds": self.tick_time,
            "subscribers": sum(len(s) for s in self.hub.subs.values()),
            "stream_delivered": self.hub.delivered,
            "stream_dropped": self.hub.dropped,
            "speedup": self.speedup,
        }


def _release(fleet: Any) -> None:
    """Close a fleet backend that holds resources (real vehicles: ports and threads)."""
    close = getattr(fleet, "close", None)
    if close is not None:
        try:
            close()
        except Exception:
            logger.exception("closing the fleet failed")
