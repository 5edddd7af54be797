"""The mission engine: flies plans on a fleet and replans them in flight.

A :class:`MissionEngine` owns one mission: its instance, its fleet backend, which
nodes have been visited (when, by whom), each UAV's track and the plan versions. It
reads no wall clock; :meth:`MissionEngine.step` moves mission time on by ``dt``:

1. the fleet advances and reports telemetry; reached nodes become visited (for good);
2. events are detected from telemetry alone: a UAV silent for ``lost_after`` seconds
   is lost, one turning home by itself with nodes left returns early, a new one has
   joined, a battery dropped suddenly or reads lower than the model predicted; a UAV
   reporting no fresh position or battery is ``stale`` (kept out of replanning until it
   reports again: it is never planned from a guess); what the fleet says (an
   autopilot's text, a refused command) becomes an event;
3. while running, any event, a shrinking battery margin or ``replan_every`` seconds
   since the last plan replan the residual instance through the front door
   (:func:`swarmsearch.plan` with ``reserve``): every replan is kept with its reason.

Battery is modelled per UAV as a consumption rate (battery seconds per second of
flight), estimated from telemetry with a prior of 1 (the model); a UAV's remaining
flight time per the model is its battery divided by that rate.

The wind is estimated from telemetry too (:mod:`swarmsearch.c2.wind`: the autopilot's
own estimate or air data where the vehicle reports them, else ground speeds along
straight legs). When the estimate moves more than :data:`WIND_CHANGE` m/s away from
the mission instance's wind, the instance takes the estimate (so margins and home
times use it) and the mission replans with it: a wind change is a replanning event.

With a fleet flying in real time (:meth:`~swarmsearch.vehicles.protocol.Fleet.now` is
not ``None``) the mission clock follows the fleet's wall clock, across a restart too.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

import swarmsearch
from swarmsearch import geo
from swarmsearch.c2.fleet import Fleet, Telemetry
from swarmsearch.c2.wind import WindEstimator
from swarmsearch.errors import SwarmSearchError
from swarmsearch.flight import wind_report
from swarmsearch.instance import Instance
from swarmsearch.plan import Plan
from swarmsearch.planners.registry import threads_option
from swarmsearch.replan import Residual, residual_instance

logger = logging.getLogger("swarmsearch")

STATES = ("created", "running", "paused", "completed", "aborted")
AIRBORNE = ("flying", "holding", "rtl")
_MODE_STATUS: dict[str | None, str] = {  # None: not known yet (no entry: kept)
    "idle": "idle",
    "mission": "flying",
    "hold": "holding",
    "rtl": "rtl",
    "landed": "home",
    "depleted": "depleted",
}
#: Seconds of flight the rate prior weighs (the model's rate 1 until data says otherwise).
RATE_PRIOR = 20.0
#: Least mission time between two replans caused by a shrinking margin.
MARGIN_COOLDOWN = 5.0
#: Change of the estimated wind (m/s, vector difference) that makes the mission replan.
WIND_CHANGE = 1.0
#: Mission seconds between two looks at the wind estimate.
WIND_CHECK_EVERY = 10.0
#: Largest share of the slowest airspeed a wind estimate may reach to be planned with.
WIND_LIMIT = 0.95
#: Relative change of ground speed between two reports that still counts as steady flight.
STEADY = 0.02
#: Stale plans thrown away in a row before the still-valid part of one is flown.
MAX_STALE = 3
#: Events after which a plan under way no longer fits the mission (its epoch moves on).
INVALIDATING = frozenset(
    {"lost", "joined", "return_early", "depleted", "battery_drop", "battery_low", "rtl"}
    | {"paused", "resumed", "aborted", "safe_action", "loiter", "wind"}
)
LEVELS = ("info", "warning", "critical")
_LEVEL = {
    "lost": "critical",
    "depleted": "critical",
    "safe_action": "critical",
    "step_failed": "critical",
    "battery_drop": "warning",
    "battery_low": "warning",
    "return_early": "warning",
    "planner_fallback": "warning",
    "zone_crossing": "critical",
    "refused": "critical",
    "start_refused": "critical",
    "no_telemetry": "critical",
    "stale": "warning",
    "wind": "warning",
    "wind_strong": "warning",
    "sighting": "critical",
}


class _QuietScores(logging.Filter):
    """Drops the front door's 'ignores node scores' warning while replanning.

    A residual instance scores its source and UAV position nodes 0, which is no
    reason to warn the operator on every replan.
    """

    def filter(self, record: logging.LogRecord) -> bool:
        return "ignores node scores" not in record.getMessage()


_QUIET = _QuietScores()


def _xy(instance: Instance, node: int) -> tuple[float, float]:
    x, y = instance.coords[node]
    return float(x), float(y)


class UnknownUavError(SwarmSearchError):
    """A command names a UAV the mission does not have."""


class MissionStateError(SwarmSearchError):
    """A command does not fit the mission's state (e.g. pausing a finished mission)."""


@dataclasses.dataclass
class Track:
    """What the engine knows of one UAV."""

    uav: int
    capacity: float
    x: float
    y: float
    status: str = "idle"
    battery: float = 1.0
    route: list[int] = dataclasses.field(default_factory=list)
    last_seen: float = 0.0
    used: float = 0.0
    airtime: float = 0.0
    anchor_battery: float = 0.0
    anchor_airtime: float = 0.0
    anchor_rate: float = 1.0
    commanded_rtl: bool = False
    #: Waypoint it holds over (sent to a sighting): out of every replan until sent home.
    loiter: int | None = None
    #: Version of the plan the route comes from (its remaining part: a suffix of that plan's).
    route_plan: int = 0
    stale: bool = False  # no fresh position/battery: x, y, battery are the last known
    #: Wall-clock time (epoch s) of the last fresh position/battery report, if any.
    fresh_wall: float | None = None

    @property
    def battery_s(self) -> float:
        """Remaining battery in seconds of flight at the model's rate."""
        return self.battery * self.capacity

    @property
    def rate(self) -> float:
        """Estimated consumption rate (1 = the model)."""
        return (self.used + RATE_PRIOR) / (self.airtime + RATE_PRIOR)

    @property
    def available(self) -> float:
        """Remaining flight time in seconds per the model and the estimated rate."""
        return self.battery_s / self.rate


@dataclasses.dataclass
class Outbox:
    """What happened since the store last saved the mission."""

    visits: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    events: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    plans: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    telemetry: list[dict[str, Any]] = dataclasses.field(default_factory=list)

    def __bool__(self) -> bool:
        return bool(self.visits or self.events or self.plans)


@dataclasses.dataclass(frozen=True)
class ReplanJob:
    """What a replan needs, snapshotted from the engine (planned outside every lock)."""

    reason: str
    epoch: int
    residual: Residual
    planner: str
    rng: int
    reserve: float
    time_limit: float | None


@dataclasses.dataclass(frozen=True)
class ReplanResult:
    """The routes of a replan in the mission's node numbering."""

    routes: dict[int, list[int]]
    stranded: tuple[int, ...]
    runtime: float | None
    fallback: str | None = None


def compute_replan(job: ReplanJob, processes: int = 1) -> ReplanResult:
    """Plan a snapshotted residual instance through the front door (no engine involved).

    ``processes``: how many replans may run at once (the planner then takes its share of
    the CPUs: :func:`~swarmsearch.planners.registry.threads_option`). If the chosen planner
    fails, the front door is asked for ``gb``.
    """
    res = job.residual
    limit = {} if job.time_limit is None else {"time_limit": job.time_limit}
    limit.update(threads_option(job.planner, processes))
    fallback = None
    logger.addFilter(_QUIET)
    try:
        try:
            plan = swarmsearch.plan(
                res.instance, job.planner, rng=job.rng, reserve=job.reserve, **limit
            )
        except SwarmSearchError as err:
            fallback = f"{job.planner} failed ({err}); used gb"
            plan = swarmsearch.plan(res.instance, "gb", reserve=job.reserve)
    finally:
        logger.removeFilter(_QUIET)
    return ReplanResult(res.to_original(plan), tuple(res.stranded), plan.runtime, fallback)


class MissionEngine:
    """One mission flown by one fleet (see the module docstring).

    Parameters
    ----------
    mission_id
        Identifier used by the store and the API.
    instance
        The mission's instance; it grows by one UAV whenever one joins.
    fleet
        The fleet backend flying it, one vehicle per UAV of ``instance``.
    planner
        Registry name of the planner used for the first plan and every replan.
    reserve
        Fraction of remaining flight time kept back at every (re)plan.
    replan_every
        Seconds of mission time between periodic replans.
    seed
        Planner seed (plan version ``i`` uses ``seed + i``).
    lost_after
        Seconds of silence after which a UAV is declared lost.
    telemetry_every
        Seconds of mission time between stored telemetry samples.
    replan_time_limit
        Time limit in seconds of a replan by a planner that takes one (the fleet is
        flying meanwhile; the first plan uses the planner's default).
    estimate_wind
        Whether to estimate the wind from telemetry and replan when it changes.
    """

    def __init__(
        self,
        mission_id: str,
        instance: Instance,
        fleet: Fleet,
        planner: str = "dp",
        reserve: float = 0.1,
        replan_every: float = 30.0,
        seed: int = 0,
        lost_after: float = 5.0,
        telemetry_every: float = 1.0,
        replan_time_limit: float = 2.0,
        name: str = "",
        estimate_wind: bool = True,
    ) -> None:
        if planner not in swarmsearch.available_planners():
            names = ", ".join(swarmsearch.available_planners())
            raise SwarmSearchError(f"unknown planner {planner!r} (choose from: {names})")
        if not 0 <= reserve < 1:
            raise SwarmSearchError(f"reserve: must be in [0, 1), got {reserve}")
        if not min(replan_every, lost_after, telemetry_every, replan_time_limit) > 0:
            raise SwarmSearchError(
                "replan_every, lost_after, telemetry_every and replan_time_limit must be > 0"
            )
        self.id = mission_id
        self.name = name or instance.name or mission_id
        self.instance = instance
        self.fleet = fleet
        self.planner = planner
        self.reserve = float(reserve)
        self.replan_every = float(replan_every)
        self.seed = int(seed)
        self.lost_after = float(lost_after)
        self.telemetry_every = float(telemetry_every)
        self.replan_time_limit = float(replan_time_limit)
        self.state = "created"
        self.clock = 0.0
        self.version = 0
        self.last_plan = 0.0
        self.last_margin = -math.inf
        self.last_sample = -math.inf
        self.visited: dict[int, tuple[float, int]] = {}
        self.tracks = [
            Track(k, float(b), *_xy(instance, instance.starts[k]))
            for k, b in enumerate(instance.budgets)
        ]
        self.outbox = Outbox()
        self.estimate_wind = bool(estimate_wind)
        self.winds = WindEstimator()
        self.last_wind_check = 0.0
        #: Who set the wind planned with ("mission": as created, "operator", "estimate")
        #: and when (mission seconds; None: as created).
        self.wind_source = "mission"
        self.wind_clock: float | None = None
        #: Via-points (lon, lat) of the leg between two nodes, for the state message.
        self._leg_vias: dict[tuple[int, int], list[list[float]]] = {}
        self._steady: dict[int, tuple[int, float]] = {}
        #: Replans asked for (their reasons) and not yet snapshotted.
        self.pending: list[str] = []
        #: Moves on with every event that changes what a plan under way was made from.
        self.epoch = 0
        self.stale = 0
        #: With True, :meth:`replan` only asks: the owner snapshots, plans elsewhere and
        #: applies (a server); with False it plans at once (tests, studies).
        self.defer_replans = False
        #: Set by the owner while a replan of this mission is being computed.
        self.planning = False
        #: Server health: failed steps in a row and the last error (shown in the state).
        self.failures = 0
        self.last_error: str | None = None
        #: Local metres to (lon, lat), set by the service for geographic instances.
        self.lonlat: Callable[[float, float], tuple[float, float]] | None = None
        self.wall: float | None = None  # the fleet's clock at the last step (real time)
        self.deferred: str | None = None  # a replan waiting for fresh telemetry
        self.skipped: set[int] = set()  # UAVs left out of a replan while stale
        self.restored = False  # loaded from a checkpoint, not stepped since

    # -- first plan and commands ---------------------------------------------------------------
    def initial_plan(self, plan: Plan | None = None, processes: int = 1) -> None:
        """Plan the whole instance (raises a :class:`SwarmSearchError` if it cannot), or
        fly ``plan``, made for the mission's instance (an experiment's plan).

        ``processes``: how many plans may run at once (as in :func:`compute_replan`)."""
        if plan is None:
            plan = swarmsearch.plan(
                self.instance,
                self.planner,
                rng=self.seed,
                reserve=self.reserve,
                **threads_option(self.planner, processes),
            )
        elif plan.instance is not self.instance:
            raise SwarmSearchError(f"mission {self.id}: the plan is for another instance")
        routes = {k: list(t[1:]) for k, t in enumerate(plan.tours)}
        for k, route in routes.items():
            self._set_route(self.tracks[k], route)
        self._record_plan("initial", routes, [], plan.runtime)

    def start(self) -> None:
        """Take off: mark the start nodes visited and upload the routes."""
        self._require("created", "start")
        self.state = "running"
        self._event("started", None, "mission started")
        for t in self.tracks:
            self._visit(self.instance.starts[t.uav], t.uav)
            if t.route and not self._idle_at_home(t):
                self.fleet.upload(t.uav, t.route)
        self.last_plan = self.clock

    def pause(self) -> None:
        """Every flying UAV holds where it is (batteries still drain)."""
        self._require("running", "pause")
        self.state = "paused"
        for t in self.tracks:
            if t.status == "flying":
                self.fleet.hold(t.uav)
        self._event("paused", None, "mission paused: UAVs hold position")

    def resume(self) -> None:
        """Replan from where everyone is and fly on."""
        self._require("paused", "resume")
        self.state = "running"
        self._event("resumed", None, "mission resumed")
        self.replan("resumed")

    def abort(self) -> None:
        """Stop the mission: every UAV in the air returns to launch."""
        if self.state in ("completed", "aborted"):
            raise MissionStateError(f"mission {self.id} is already {self.state}")
        self.state = "aborted"
        for t in self.tracks:
            if t.status in AIRBORNE:
                self._send_home(t, "abort")
        self._event("aborted", None, "mission aborted: all UAVs return to launch")

    def rtl(self, uav: int | None = None) -> None:
        """Return to launch: one UAV (the others replan) or, with ``None``, all of them."""
        if self.state not in ("running", "paused"):
            raise MissionStateError(f"RTL needs a running or paused mission, it is {self.state}")
        if uav is None:
            for t in self.tracks:
                if t.status in ("flying", "holding"):
                    self._send_home(t, "operator RTL (all)")
            return
        t = self.track(uav)
        if t.status not in ("flying", "holding"):
            raise MissionStateError(f"UAV {uav + 1} is {t.status}, not flying: nothing to return")
        self._send_home(t, "operator RTL")
        if self.state == "running":
            self.replan(f"UAV {uav + 1} returning to launch")

    def loiter(self, uav: int, x: float, y: float) -> int:
        """Send one UAV to hold over the waypoint nearest ``(x, y)`` (a sighting).

        The others replan to cover its waypoints; it stays out of every replan until it
        is sent home (by the operator, or when its battery needs the flight home).
        Returns the waypoint.
        """
        if self.state not in ("running", "paused"):
            raise MissionStateError(f"loiter needs a running or paused mission, it is {self.state}")
        t = self.track(uav)
        if t.status not in ("flying", "holding"):
            raise MissionStateError(f"UAV {uav + 1} is {t.status}, not flying: it cannot be sent")
        xy = np.asarray(self.instance.coords, dtype=float)
        node = int(np.argmin(np.hypot(xy[:, 0] - x, xy[:, 1] - y)))
        t.loiter, t.route = node, [node]
        self.fleet.upload(uav, [node])
        t.status = "flying"
        self._event(
            "loiter", uav, f"UAV {uav + 1} sent to hold over the sighting (waypoint {node})"
        )
        if self.state == "running":
            self.replan(f"UAV {uav + 1} sent to the target")
        return node

    def inject(self, fault: Mapping[str, Any]) -> dict[str, Any]:
        """Pass a fault to the fleet (a simulator); the engine finds out from telemetry."""
        if self.state in ("completed", "aborted"):
            raise MissionStateError(f"mission {self.id} is {self.state}: no faults to inject")
        if not isinstance(fault, Mapping):
            raise SwarmSearchError("a fault must be a JSON object")
        for key, value in fault.items():
            if isinstance(value, float) and not math.isfinite(value):
                raise SwarmSearchError(f"{key}: must be a finite number, got {value}")
        uav = fault.get("uav")
        if isinstance(uav, int) and not isinstance(uav, bool):
            self.track(uav)
        done = self.fleet.inject(fault)
        who = "" if done.get("uav") is None else f" on UAV {done['uav'] + 1}"
        extra = ", ".join(f"{k} {v:g}" for k, v in done.items() if k in ("amount", "budget"))
        self._event(
            "fault", done.get("uav"), f"fault injected: {done['kind']}{who} {extra}".strip()
        )
        return done

    def set_wind(self, wind: Any, who: str = "operator") -> None:
        """Plan with ``wind`` (``[wx, wy]`` m/s towards east/north) from now on.

        For the operator (API and page) and forecasts; a running mission replans at once.
        Telemetry may correct it later (a change beyond :data:`WIND_CHANGE` replans again).

        Raises
        ------
        SwarmSearchError
            If ``wind`` is not a pair of finite numbers or is too close to the slowest
            airspeed (:data:`WIND_LIMIT`).
        """
        if self.state in ("completed", "aborted"):
            raise MissionStateError(f"mission {self.id} is {self.state}: no wind to set")
        if (
            isinstance(wind, (str, bytes))
            or not isinstance(wind, (list, tuple))
            or len(wind) != 2
            or not all(
                isinstance(w, (int, float)) and not isinstance(w, bool) and math.isfinite(w)
                for w in wind
            )
        ):
            raise SwarmSearchError(f"wind: must be a pair [wx, wy] of finite m/s, got {wind!r}")
        slowest = min(self.instance.speeds)
        speed, origin = wind_report((float(wind[0]), float(wind[1])))
        if speed >= WIND_LIMIT * slowest:
            raise SwarmSearchError(
                f"wind: {speed:g} m/s is too close to the slowest airspeed ({slowest:g} m/s)"
            )
        self.instance = self.instance.replace(wind=[float(wind[0]), float(wind[1])])
        self.wind_source, self.wind_clock = who, self.clock
        self._event("wind", None, f"wind set by the {who}: {speed:.1f} m/s from {origin:.0f} deg")
        if self.state == "running":
            self.replan(f"wind set by the {who}")

    def track(self, uav: int) -> Track:
        """The track of UAV ``uav`` or a clear :class:`UnknownUavError`."""
        if not 0 <= uav < len(self.tracks):
            raise UnknownUavError(f"unknown UAV {uav + 1} (UAVs 1..{len(self.tracks)})")
        return self.tracks[uav]

    @property
    def active(self) -> bool:
        """Whether stepping the mission still changes anything."""
        if self.state in ("running", "paused"):
            return True
        return self.state == "aborted" and any(t.status in AIRBORNE for t in self.tracks)

    # -- time ----------------------------------------------------------------------------------
    def step(self, dt: float) -> None:
        """Move mission time on by ``dt`` seconds (no wall clock involved)."""
        if not self.active or dt <= 0:
            return
        now = self.fleet.now()
        if now is not None:  # real time: the clock follows the fleet's, outages included
            dt = max(now - self.wall, 0.0) if self.wall is not None else dt
            self.wall = now
            if self.restored:  # the server's own outage is no silence of the vehicles
                self.restored = False
                for t in self.tracks:
                    t.last_seen = max(t.last_seen, self.clock + dt)
        self.clock += dt
        reasons: list[str] = []
        seen = set()
        refused = False
        for tel in self.fleet.advance(dt):
            while tel.uav >= len(self.tracks):
                reasons.append(self._join(tel))
            seen.add(tel.uav)
            reasons.extend(self._absorb(self.tracks[tel.uav], tel, dt))
            refused |= self.tracks[tel.uav].status == "idle" and any(
                n.kind == "refused" for n in tel.notices
            )
        for t in self.tracks:
            if t.uav not in seen and t.status in (*AIRBORNE, "idle"):
                if self.clock - t.last_seen > self.lost_after:
                    t.status, t.route = "lost", []
                    self._event(
                        "lost", t.uav, f"UAV {t.uav + 1} lost: silent for {self.lost_after} s"
                    )
                    reasons.append(f"UAV {t.uav + 1} lost")
        if self.state == "running":
            reasons.extend(self._wind_change())
            self._loiter_watchdog()
            reasons.extend(self._margins())
            if not reasons and self.clock - self.last_plan >= self.replan_every:
                reasons.append("periodic")
            if reasons:
                self.replan("; ".join(dict.fromkeys(reasons)))
            if self.defer_replans and (self.pending or self.planning):
                self.reserve_watchdog()
            if not any(t.status in AIRBORNE for t in self.tracks):
                if refused:  # nobody could take off: not a finished mission
                    self.state = "paused"
                    self._event(
                        "start_refused",
                        None,
                        "mission paused: no UAV could take off (see the refusals); "
                        "resume to try again",
                    )
                else:
                    self.state = "completed"
                    cov = self.coverage
                    self._event("completed", None, f"mission completed: coverage {cov:.1%}")
        elif self.state == "paused":
            self._paused_watchdog()
        self._sample()

    def _absorb(self, t: Track, tel: Telemetry, dt: float) -> list[str]:
        reasons = []
        before, battery_before, was_stale = t.status, t.battery_s, t.stale
        if self.estimate_wind and not tel.stale and not was_stale:
            self._observe_wind(t, tel, dt)  # before the track moves: it compares positions
        t.last_seen, t.stale = self.clock, tel.stale
        if not tel.stale:
            t.fresh_wall = time.time()
        if tel.x is not None and tel.y is not None:
            t.x, t.y = tel.x, tel.y
        if tel.battery is not None:
            t.battery = tel.battery
        for notice in tel.notices:
            self._event(notice.kind, t.uav, notice.message)
        if t.stale and not was_stale:
            self._event("stale", t.uav, f"UAV {t.uav + 1}: no fresh position/battery, not planned")
        elif was_stale and not t.stale and t.uav in self.skipped:  # plan it now
            reasons.extend([self.deferred] if self.deferred else [])
            reasons.append(f"UAV {t.uav + 1} reports again")
            self.deferred = None
            self.skipped.discard(t.uav)
        for node in tel.reached:
            self._visit(node, t.uav)
            if node in t.route:
                t.route = t.route[t.route.index(node) + 1 :]
        status = _MODE_STATUS.get(tel.mode, before)
        if before in AIRBORNE and status in AIRBORNE and not (t.stale or was_stale):
            used = battery_before - t.battery_s
            if used > 2.5 * dt * max(t.rate, 1.0) + 0.01 * t.capacity:
                self._event(
                    "battery_drop", t.uav, f"UAV {t.uav + 1} battery dropped by {used:.0f} s"
                )
                reasons.append(f"UAV {t.uav + 1} battery drop")
            else:
                t.used += max(used, 0.0)
                t.airtime += dt
        nodes_left = [v for v in t.route if v != self.instance.source]
        if status == "rtl" and before != "rtl" and not t.commanded_rtl and nodes_left:
            self._event("return_early", t.uav, f"UAV {t.uav + 1} is returning early on its own")
            reasons.append(f"UAV {t.uav + 1} returns early")
        if status == "depleted" and before != "depleted":
            self._event(
                "depleted", t.uav, f"UAV {t.uav + 1} ran out of battery away from the source"
            )
            reasons.append(f"UAV {t.uav + 1} down")
        if status == "home" and before in AIRBORNE:
            self._event("landed", t.uav, f"UAV {t.uav + 1} landed at the source")
        t.status = status
        if status in ("home", "rtl", "depleted"):
            t.route = []
        if status == "flying" and t.airtime > t.anchor_airtime and not t.stale:
            predicted = t.anchor_battery - t.anchor_rate * (t.airtime - t.anchor_airtime)
            if t.battery_s < predicted - max(0.03 * t.capacity, 5.0):
                self._event(
                    "battery_low",
                    t.uav,
                    f"UAV {t.uav + 1} battery {t.battery_s:.0f} s, "
                    f"model predicted {predicted:.0f} s",
                )
                t.anchor_battery, t.anchor_airtime = t.battery_s, t.airtime
                t.anchor_rate = t.rate
                reasons.append(f"UAV {t.uav + 1} battery below model")
        return reasons

    def _observe_wind(self, t: Track, tel: Telemetry, dt: float) -> None:
        """Feed the wind estimator: the autopilot's own wind estimate if reported, else air
        data if reported, else steady flight along a leg."""
        if tel.wind is not None:
            if _MODE_STATUS.get(tel.mode) in AIRBORNE:
                self.winds.add_wind(self.clock, tel.wind)
            return
        if tel.velocity is not None and tel.airspeed is not None and tel.heading is not None:
            if _MODE_STATUS.get(tel.mode) in AIRBORNE:
                self.winds.add_air(self.clock, tel.velocity, tel.airspeed, tel.heading)
            return
        steady = self._steady.pop(t.uav, None)
        if t.status != "flying" or tel.mode != "mission" or tel.reached or not t.route:
            return
        if tel.x is None or tel.y is None:
            return
        dx, dy = tel.x - t.x, tel.y - t.y
        moved = math.hypot(dx, dy)
        tx, ty = _xy(self.instance, t.route[0])
        ahead = math.hypot(tx - t.x, ty - t.y)
        if moved == 0 or ahead == 0 or dt <= 0:
            return
        if (dx * (tx - t.x) + dy * (ty - t.y)) / (moved * ahead) < 0.999:
            return  # not on the straight leg to its next waypoint
        ground = moved / dt
        self._steady[t.uav] = (t.route[0], ground)
        if steady is not None and steady[0] == t.route[0]:
            if abs(ground - steady[1]) <= STEADY * steady[1]:
                airspeed = self.instance.speeds[t.uav]
                self.winds.add_track(self.clock, (dx / moved, dy / moved), ground, airspeed)

    def _wind_change(self) -> list[str]:
        """Replan with the estimated wind when it differs from the one planned with."""
        if not self.estimate_wind or self.clock - self.last_wind_check < WIND_CHECK_EVERY:
            return []
        self.last_wind_check = self.clock
        estimate = self.winds.estimate()
        inst = self.instance
        if estimate is None:
            return []
        change = math.hypot(estimate[0] - inst.wind[0], estimate[1] - inst.wind[1])
        if change <= WIND_CHANGE:
            return []
        speed, origin = wind_report(estimate)
        if speed >= WIND_LIMIT * min(inst.speeds):
            self._event(
                "wind_strong",
                None,
                f"estimated wind {speed:.1f} m/s from {origin:.0f} deg is too close to the "
                f"slowest airspeed ({min(inst.speeds):g} m/s): still planning with the old wind",
            )
            return []
        was, was_from = wind_report(inst.wind)
        self.instance = inst.replace(wind=estimate)
        self.wind_source, self.wind_clock = "estimate", self.clock
        self._event(
            "wind",
            None,
            f"wind estimated at {speed:.1f} m/s from {origin:.0f} deg "
            f"(planned with {was:.1f} m/s from {was_from:.0f} deg)",
        )
        return ["wind changed"]

    def _join(self, tel: Telemetry) -> str:
        k = len(self.tracks)
        inst = self.instance
        # a UAV that joins flies at the default speed and takes the longest take-off and
        # landing of the fleet (as the simulator does; a real one may report better)
        self.instance = inst.replace(
            budgets=[*inst.budgets, tel.capacity],
            starts=[*inst.starts, inst.source],
            speeds=[*inst.speeds, inst.speed],
            takeoff_time=[*inst.takeoff_time, max(inst.takeoff_time)],
            landing_time=[*inst.landing_time, max(inst.landing_time)],
        )
        sx, sy = _xy(inst, inst.source)
        self.tracks.append(Track(k, tel.capacity, sx, sy, last_seen=self.clock))
        self._event("joined", k, f"UAV {k + 1} joined with {tel.capacity:.0f} s of flight")
        return f"UAV {k + 1} joined"

    def _margins(self) -> list[str]:
        """Replan when a flying UAV's route home no longer fits its battery with margin."""
        hard, soft = False, False
        for t in self.tracks:
            if t.status != "flying" or t.stale:
                continue
            need = self.route_time(t)
            hard |= need > t.available
            soft |= need > t.available * (1.0 - self.reserve / 2)
        if hard or (soft and self.clock - self.last_margin >= MARGIN_COOLDOWN):
            self.last_margin = self.clock
            return ["battery margin"]
        return []

    def _loiter_watchdog(self) -> None:
        for t in self.tracks:
            if t.loiter is not None and t.status in ("flying", "holding"):
                if t.available * (1 - self.reserve) < self.home_time(t):
                    self._send_home(t, "battery low: leaves the target")

    def _paused_watchdog(self) -> None:
        for t in self.tracks:
            if t.status == "holding" and t.available * (1 - self.reserve) < self.home_time(t):
                self._send_home(t, "battery low while paused")

    # -- replanning ----------------------------------------------------------------------------
    def replan(self, reason: str) -> None:
        """Replan now, or with :attr:`defer_replans` ask the owner to (see :meth:`prepare_replan`).

        Synchronously: snapshot (:meth:`prepare_replan`), plan (:func:`compute_replan`)
        and apply (:meth:`apply_replan`), the same three steps a server runs with the
        planning in a worker thread.
        """
        self.pending.append(reason)
        if self.defer_replans:
            return
        job = self.prepare_replan()
        if job is not None:
            self.apply_replan(job, compute_replan(job))

    @property
    def wants_replan(self) -> bool:
        """Whether a replan has been asked for and not yet snapshotted."""
        return bool(self.pending)

    def prepare_replan(self, lag: float = 0.0) -> ReplanJob | None:
        """Snapshot what the planner needs; UAVs that cannot keep the reserve go home now.

        ``lag`` is the mission time the plan may take to come back: it is taken off
        each UAV's remaining flight time, since the UAVs fly on meanwhile. Returns
        ``None`` (after recording a plan without routes) when nobody can be planned.
        """
        reason = "; ".join(dict.fromkeys(self.pending)) or "operator"
        self.pending = []
        positions: list[tuple[float, float] | None] = []
        remaining: list[float] = []
        candidates = [t for t in self.tracks if t.status in ("flying", "holding", "idle")]
        if candidates and all(t.stale for t in candidates):  # only guesses: wait for reports
            self.deferred = reason
            self.skipped |= {t.uav for t in candidates}
            logger.info("mission %s: replan (%s) waits for fresh telemetry", self.id, reason)
            return None
        for t in self.tracks:
            plannable = (
                t.status in ("flying", "holding", "idle") and not t.stale and t.loiter is None
            )
            if t.stale and t.status in ("flying", "holding", "idle"):
                self.skipped.add(t.uav)
            if plannable and t.available * (1 - self.reserve) < self.home_time(t):
                self._send_home(t, "cannot keep the reserve")
                plannable = False
            if plannable and t.status == "idle" and self.home_time(t) == 0:
                sortie = self.instance.takeoff_time[t.uav] + self.instance.landing_time[t.uav]
                plannable = t.available * (1 - self.reserve) >= sortie  # else it stays down
            positions.append((t.x, t.y) if plannable else None)
            remaining.append(max(t.available - lag, 0.0) if plannable else 0.0)
        if not any(p is not None for p in positions):
            self._record_plan(reason, {}, [], None)
            return None
        airborne = [t.status != "idle" for t in self.tracks]
        res = residual_instance(
            self.instance,
            self.visited,
            positions,
            remaining,
            airborne=airborne,
            wind=self.instance.wind,  # the estimated wind, once telemetry has told it
        )
        spec = swarmsearch.available_planners()[self.planner]
        limit = self.replan_time_limit if spec.time_limit else None
        return ReplanJob(
            reason, self.epoch, res, self.planner, self.seed + self.version, self.reserve, limit
        )

    def apply_replan(self, job: ReplanJob, result: ReplanResult) -> bool:
        """Fly the new routes if the mission is still as it was planned; else replan again.

        A plan is stale when something changed what it was planned from (a UAV lost,
        joined, sent home, a command, ...: :attr:`epoch` moved on). A stale plan is
        thrown away and the replan asked for again, at most :data:`MAX_STALE` times in
        a row; then the part of it that is still valid is flown. Returns whether the
        plan was applied.
        """
        if self.state not in ("running", "paused") or (
            job.epoch != self.epoch and self.stale < MAX_STALE
        ):
            if self.state in ("running", "paused"):
                self.stale += 1
                self.pending.append(job.reason)
            logger.info("mission %s: plan for %r is stale, not flown", self.id, job.reason)
            return False
        self.stale = 0
        if result.fallback:
            self._event("planner_fallback", None, result.fallback)
        routes: dict[int, list[int]] = {}
        for k, route in result.routes.items():
            t = self.tracks[k]
            if t.status not in ("flying", "holding", "idle") or t.loiter is not None:
                continue  # changed since the snapshot (the stale-but-flown case)
            routes[k] = [v for v in route if v not in self.visited or v == self.instance.source]
        for k, route in routes.items():
            t = self.tracks[k]
            self._set_route(t, route)
            if self._idle_at_home(t):
                continue
            self.fleet.upload(k, route)
            if t.status == "holding" and self.state == "running":
                t.status = "flying"
        for k in result.stranded:
            self._send_home(self.tracks[k], "cannot keep the reserve")
        self._record_plan(job.reason, routes, list(result.stranded), result.runtime)
        return True

    def reserve_watchdog(self) -> None:
        """While a replan is under way: send home any UAV that can no longer keep the reserve."""
        for t in self.tracks:
            if t.status == "flying" and t.available * (1 - self.reserve) < self.home_time(t):
                self._send_home(t, "cannot keep the reserve")

    def safe_action(self, action: str, why: str) -> None:
        """Command every airborne UAV to ``hold`` (the mission pauses) or ``rtl``.

        Used by the server when the mission keeps failing; each command is tried on
        its own so one broken vehicle does not keep the others from being told.
        """
        for t in self.tracks:
            if t.status not in AIRBORNE:
                continue
            try:
                if action == "rtl":
                    self._send_home(t, why)
                elif t.status == "flying":
                    self.fleet.hold(t.uav)
                    t.status = "holding"
            except Exception:
                logger.exception("mission %s: %s of UAV %d failed", self.id, action, t.uav + 1)
        if self.state == "running":
            self.state = "paused" if action == "hold" else "aborted"
        self._event("safe_action", None, f"safe action {action}: {why}", level="critical")

    def _set_route(self, t: Track, route: list[int]) -> None:
        t.route = list(route)
        t.anchor_battery, t.anchor_airtime, t.anchor_rate = t.battery_s, t.airtime, t.rate

    def _idle_at_home(self, t: Track) -> bool:
        """An idle UAV at the source with nowhere to go stays on the ground."""
        return t.status == "idle" and t.route == [self.instance.source] and self.home_time(t) == 0

    def _send_home(self, t: Track, why: str) -> None:
        t.commanded_rtl, t.route, t.loiter = True, [], None
        if t.status in AIRBORNE:
            t.status = "rtl"
            self.fleet.rtl(t.uav)
            self._event("rtl", t.uav, f"UAV {t.uav + 1} returns to launch: {why}")

    def _record_plan(
        self, reason: str, routes: Mapping[int, list[int]], home: list[int], runtime: float | None
    ) -> None:
        self.version += 1
        self.last_plan = self.clock
        planned = set(self.visited) | {v for r in routes.values() for v in r}
        planned.add(self.instance.source)
        entry = {
            "version": self.version,
            "clock": self.clock,
            "reason": reason,
            "planner": self.planner,
            "routes": {str(k): r for k, r in routes.items()},
            "home": sorted(set(home)),
            "planned_coverage": len(planned) / self.instance.n,
            "runtime": runtime,
        }
        self.outbox.plans.append(entry)
        logger.info("mission %s: plan v%d (%s)", self.id, self.version, reason)
        for k in routes:
            self.tracks[k].route_plan = self.version
        origins = {k: (self.tracks[k].x, self.tracks[k].y) for k in routes}
        found = geo.crossings(self.instance, routes, origins)
        if found:
            text = geo.describe_crossings(found, number_from=1)
            self._event("zone_crossing", None, f"plan v{self.version}: {text}")

    # -- figures -------------------------------------------------------------------------------
    def home_time(self, t: Track) -> float:
        """Flight time in seconds from the UAV's position straight to the source, landing
        included (0 for a UAV on the ground at the source), from the instance's model."""
        inst = self.instance
        legs = inst.time_between((t.x, t.y), inst.coords[inst.source], t.uav)
        if legs > 0 or t.status in AIRBORNE:  # airborne over the source: it must still land
            return legs + inst.landing_time[t.uav]
        return 0.0

    def route_time(self, t: Track) -> float:
        """Flight time in seconds from the UAV's position along its route to the source:
        legs at its speed in the wind, waypoint overheads and landing (instance's model)."""
        inst = self.instance
        route = t.route or [inst.source]
        pts = np.vstack([[t.x, t.y], inst.coords[route]])
        legs = float(inst.leg_times(pts[:-1], pts[1:], t.uav).sum())
        idx = np.asarray(route, dtype=np.intp)
        arrivals = np.count_nonzero(idx != inst.source) - np.count_nonzero(
            (idx[1:] == idx[:-1]) & (idx[1:] != inst.source)
        )
        if legs == 0 and arrivals == 0:
            return 0.0
        return legs + inst.waypoint_time * int(arrivals) + inst.landing_time[t.uav]

    @property
    def coverage(self) -> float:
        """Fraction of the nodes visited, the source included."""
        return len(set(self.visited) | {self.instance.source}) / self.instance.n

    def state_message(self) -> dict[str, Any]:
        """The live state sent on the stream and by ``GET /api/missions/{id}``."""
        planned = set(self.visited) | {v for t in self.tracks for v in t.route}
        planned.add(self.instance.source)
        speed, origin = wind_report(self.instance.wind)
        return {
            "type": "state",
            "mission": self.id,
            "name": self.name,
            "state": self.state,
            "clock": round(self.clock, 3),
            "coverage": self.coverage,
            "visited": len(set(self.visited) | {self.instance.source}),
            "nodes": self.instance.n,
            "progress": len(set(self.visited) | {self.instance.source}) / len(planned),
            "plan_version": self.version,
            "planner": self.planner,
            "wind": list(self.instance.wind),  # planned with (m/s towards east, north)
            "wind_speed": round(speed, 2),
            "wind_from": round(origin, 1),  # degrees true it blows from (meteorological)
            "wind_source": self.wind_source,
            "wind_clock": self.wind_clock,
            "degraded": self.failures > 0,
            "failures": self.failures,
            "last_error": self.last_error,
            "replanning": self.planning or bool(self.pending),
            "uavs": [self._uav_message(t) for t in self.tracks],
        }

    def _uav_message(self, t: Track) -> dict[str, Any]:
        out: dict[str, Any] = {
            "uav": t.uav + 1,
            "status": t.status,
            "x": round(t.x, 2),
            "y": round(t.y, 2),
            "battery": round(t.battery, 4),
            "flight_left": round(t.available, 1),
            "rate": round(t.rate, 4),
            "next": t.route[0] if t.route else None,
            "route_left": len(t.route),
            # the plan whose route this is the rest of: the page draws that plan's route,
            # which the via-points below fit, not the newest plan it may not have yet
            "route_plan": t.route_plan,
            "stale": t.stale,
            # wall seconds since the vehicle last reported a fresh position/battery (None:
            # never): the page shows this age, not how long its values have not changed
            "telemetry_age": (
                None if t.fresh_wall is None else round(max(0.0, time.time() - t.fresh_wall), 1)
            ),
        }
        home = self.home_time(t)  # per the flight model: wind, zones, landing (inf: no way)
        out["home_time"] = round(home, 1) if math.isfinite(home) else None
        if t.loiter is not None:
            out["loiter"] = t.loiter
        if self.lonlat is not None:
            out["lon"], out["lat"] = self.lonlat(t.x, t.y)
            out["vias"] = self._vias(t)
        return out

    def _vias(self, t: Track) -> dict[str, list[list[float]]]:
        """Via-points (lon, lat) of the legs still to fly that detour round no-fly zones.

        Keyed by leg: leg ``i`` ends at ``route[i]`` (leg 0 from where the UAV is; a UAV
        returning to launch flies one leg to the source); straight legs are left out, so
        the message grows only with the detours. The route drawn is the UAV's position,
        each leg's via-points and its end node in turn: the path the fleet flies
        (:meth:`~swarmsearch.instance.Instance.leg_route`, as the simulator and uploads).
        Only the simulator routes a return to launch; a real autopilot's RTL flies its
        own way home (straight), so it gets no via-points.
        """
        inst = self.instance
        if inst.airspace is None or t.status not in ("idle", *AIRBORNE):
            return {}
        if t.status == "rtl" and self.fleet.kind != "sim":
            return {}
        route = [inst.source] if t.status == "rtl" else t.route
        out: dict[str, list[list[float]]] = {}
        for i, node in enumerate(route):
            if i == 0:
                via = self._lonlat_vias((t.x, t.y), inst.coords[node])
            else:
                via = self._node_vias(route[i - 1], node)
            if via:
                out[str(i)] = via
        return out

    def _node_vias(self, a: int, b: int) -> list[list[float]]:
        """:meth:`_lonlat_vias` of the leg between nodes ``a`` and ``b``, kept (they never move)."""
        key = (a, b)
        if key not in self._leg_vias:
            if len(self._leg_vias) > 4 * self.instance.n:  # old plans' legs: start afresh
                self._leg_vias.clear()
            coords = self.instance.coords
            self._leg_vias[key] = self._lonlat_vias(coords[a], coords[b])
        return self._leg_vias[key]

    def _lonlat_vias(self, a: Any, b: Any) -> list[list[float]]:
        """Via-points of the leg ``a -> b`` (metres) in lon/lat, 7 decimals (about 1 cm)."""
        assert self.lonlat is not None
        try:
            via = self.instance.leg_route(a, b)
        except SwarmSearchError:  # an end in a zone: the plan's zone_crossing event says so
            return []
        return [[round(c, 7) for c in self.lonlat(float(x), float(y))] for x, y in via]

    # -- bookkeeping ---------------------------------------------------------------------------
    def _require(self, state: str, action: str) -> None:
        if self.state != state:
            raise MissionStateError(f"cannot {action} mission {self.id}: it is {self.state}")

    def _visit(self, node: int, uav: int) -> None:
        if node == self.instance.source or node in self.visited:
            return
        self.visited[node] = (self.clock, uav)
        self.outbox.visits.append({"node": node, "uav": uav, "clock": self.clock})

    def _event(self, kind: str, uav: int | None, message: str, level: str | None = None) -> None:
        level = level or _LEVEL.get(kind, "info")
        entry = {"clock": self.clock, "kind": kind, "uav": uav, "message": message}
        self.outbox.events.append(entry | {"level": level})
        if kind in INVALIDATING:
            self.epoch += 1
        log = logger.warning if level == "critical" else logger.info
        log("mission %s: %s", self.id, message)

    def _sample(self) -> None:
        if self.clock - self.last_sample < self.telemetry_every:
            return
        self.last_sample = self.clock
        for t in self.tracks:
            if t.status != "lost" and not t.stale:  # a stale position is no sample
                self.outbox.telemetry.append(
                    {"uav": t.uav, "clock": self.clock, "x": t.x, "y": t.y}
                    | {"battery": t.battery, "status": t.status}
                )

    def take_outbox(self) -> Outbox:
        """Hand over (and forget) what happened since the last call."""
        out, self.outbox = self.outbox, Outbox()
        return out

    # -- checkpoints ---------------------------------------------------------------------------
    def checkpoint(self) -> dict[str, Any]:
        """The engine's state, JSON-ready (visited nodes are saved separately)."""
        return {
            "state": self.state,
            "clock": self.clock,
            "version": self.version,
            "last_plan": self.last_plan,
            "instance": self.instance.to_dict(),
            "tracks": [dataclasses.asdict(t) for t in self.tracks],
            "wall": self.wall,
            "wind_source": self.wind_source,
            "wind_clock": self.wind_clock,
            "fleet_kind": self.fleet.kind,
            "fleet": self.fleet.snapshot(),
        }

    def restore(self, saved: Mapping[str, Any], visited: Mapping[int, tuple[float, int]]) -> None:
        """Load a :meth:`checkpoint` and the visited nodes back into this engine."""
        self.state = saved["state"]
        self.clock = float(saved["clock"])
        self.version = int(saved["version"])
        self.last_plan = float(saved["last_plan"])
        self.tracks = [Track(**t) for t in saved["tracks"]]
        self.visited = dict(visited)
        wall = saved.get("wall")
        self.wall = float(wall) if wall is not None else None
        self.wind_source = str(saved.get("wind_source", "mission"))
        wind_clock = saved.get("wind_clock")
        self.wind_clock = float(wind_clock) if wind_clock is not None else None
        self.restored = True
        for t in self.tracks:  # where they are now is unknown until they report
            t.stale = t.stale or (self.wall is not None and t.status in (*AIRBORNE, "idle"))
