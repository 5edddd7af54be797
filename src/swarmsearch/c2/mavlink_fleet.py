"""MAVLink vehicles behind the vehicle protocol (:class:`~swarmsearch.vehicles.protocol.Fleet`).

Each UAV of the mission is one autopilot on its own MAVSDK connection URL. Nothing here
simulates and nothing is guessed: :meth:`MavlinkFleet.advance` reports what each
vehicle sent recently, and what it did not send is unknown (``None``), never a default.

* **Telemetry is asked for.** On connecting, and again whenever position or battery
  has gone quiet (a reconnect, a rebooted vehicle), the link asks the vehicle for its
  streams (:meth:`~swarmsearch.vehicles.protocol.Autopilot.request_telemetry`:
  ``MAV_CMD_SET_MESSAGE_INTERVAL``, and ``REQUEST_DATA_STREAM`` for ArduPilot, which
  streams nothing until asked). A vehicle that heartbeats but still sends no position
  or battery ``timeout`` seconds later raises a ``no_telemetry`` alert.
* **Unknown is unknown.** Position and battery older than ``stale_after`` are reported
  as ``None``: the engine shows the UAV as stale, does not plan it from a guess and
  infers nothing from it. A vehicle silent altogether is not reported (the engine
  declares it lost after its ``lost_after``).
* **Commands run on a worker thread per vehicle** (the engine never waits for a radio
  link); a newer command replaces one still waiting and cancels an upload in progress.
  Before deciding anything a command waits (up to ``timeout``) for fresh telemetry:
  heartbeat (armed, mode), landed state, position. Airborne, the vehicle keeps flying:
  the new mission has no takeoff item and its current item is set to the new first
  item; on the ground the pre-flight checks must pass first (3D GPS fix, pre-arm
  checks, a position; waited for up to ``ready_timeout``), then it is armed and
  started. A refusal becomes a ``refused`` alert quoting the autopilot's own reason
  (its ``STATUSTEXT``), and a vehicle still on the ground is disarmed again.
* **Visits come from evidence only**: ``MISSION_ITEM_REACHED`` received live for the
  mission this link uploaded, ``MISSION_CURRENT`` moving on from the item this link set
  current (never an index kept from an older mission), or a position within
  ``reach_radius`` of a waypoint of the mission being flown.
* **Mission semantics.** The mission's own final RTL item is reported as ``rtl``
  (the engine takes it as the planned end); a route equal to what the vehicle is still
  flying is not uploaded again (ArduPilot restarts its current leg on every upload).
* **Air data where the vehicle sends it**: ground velocity (``GLOBAL_POSITION_INT``),
  heading and airspeed (``VFR_HUD``) and the autopilot's own wind estimate (ArduPilot
  ``WIND``, PX4 ``WIND_COV``) feed the mission's wind estimate
  (:mod:`swarmsearch.c2.wind`); they are reported in the air only (on the ground they
  say nothing of the wind), heading and airspeed not from a vehicle that hovers
  (:data:`HOVERING_TYPES`: its nose need not follow the air velocity). Each has its
  own freshness (older than
  ``stale_after``: ``None``); values not finite or out of bounds (speeds above
  :data:`MAX_SPEED`) are dropped and logged; vectors and headings are turned from
  north/east at the vehicle into the instance's frame as positions are
  (:meth:`MavlinkFleet.axes`).
* The autopilot's ``STATUSTEXT`` of severity warning or worse becomes a notice (the
  engine's event log), at most once per text every :data:`TEXT_REPEAT` seconds.
* From a command until the vehicle's flight mode shows it (or :data:`INTENT_GRACE`
  seconds after the vehicle accepted it) the mode the command leads to is reported:
  the engine must not take a vehicle it just started for idle (and end the mission),
  nor one it just sent home for flying (and give it a route again), nor one that sits
  disarmed in a mission mode after an earlier flight not seen by this link for landed
  (a new mission on it would end at once). A refused command ends this at once.
"""

from __future__ import annotations

import collections
import dataclasses
import logging
import math
import threading
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from swarmsearch.errors import SwarmSearchError, UnsupportedError
from swarmsearch.instance import Instance
from swarmsearch.vehicles.protocol import Autopilot, Connect, Notice, Telemetry

logger = logging.getLogger("swarmsearch")

#: MAVSDK flight modes and the fleet mode each one means (others: see :func:`fleet_mode`).
FLIGHT_MODES = {
    "MISSION": "mission",
    "TAKEOFF": "mission",
    "HOLD": "hold",
    "RETURN_TO_LAUNCH": "rtl",
    "LAND": "rtl",
}
#: Landed states in which the vehicle is in the air.
AIRBORNE_STATES = ("IN_AIR", "TAKING_OFF", "LANDING")

#: Options of a ``mavlink`` fleet and their defaults (``connections`` has none).
DEFAULTS: dict[str, Any] = {
    "timeout": 10.0,  # s: heartbeat wait, each transfer / command, fresh telemetry wait
    "stale_after": 3.0,  # s after which a value (or the vehicle) is no longer fresh
    "arm": True,  # arm a vehicle on the ground before starting its mission
    "home_radius": 15.0,  # m: landed this close to the source counts as home
    "reach_radius": 5.0,  # m: a position this close to a waypoint is evidence of a visit
    "ready_timeout": 30.0,  # s: wait for the pre-flight checks before giving up
    "rate": 4.0,  # Hz: telemetry rate asked for
}
#: Seconds between two connection attempts of a vehicle that did not answer.
RETRY_DELAY = 1.0
#: Seconds after a command was accepted during which the mode it leads to is reported
#: until the vehicle's own flight mode (heartbeat, about 1 Hz) shows it.
INTENT_GRACE = 5.0
#: Seconds before the same autopilot text is passed on again.
TEXT_REPEAT = 10.0
#: Seconds the worker sleeps between housekeeping rounds (re-asking for telemetry).
HOUSEKEEPING = 0.5
#: A route's mission items and each node's item seq, by (takeoff, ardupilot).
Missions = dict[tuple[bool, bool], tuple[list[Any], list[int]]]
#: ``STATUSTEXT`` severities passed on as notices (0 emergency .. 4 warning).
TEXT_NOTICE = 4


@dataclasses.dataclass
class VehicleState:
    """The latest telemetry of one vehicle, each value with the time it arrived."""

    lat: float | None = None
    lon: float | None = None
    alt: float | None = None
    battery: float | None = None
    flight_mode: str | None = None
    landed_state: str | None = None
    armed: bool | None = None
    current: tuple[int, int] | None = None
    gps_fix: int | None = None
    prearm: bool | None = None
    velocity: tuple[float, float] | None = None  # ground velocity (north, east) m/s
    heading: float | None = None  # degrees true
    airspeed: float | None = None  # m/s
    wind: tuple[float, float] | None = None  # the autopilot's estimate (north, east) m/s
    vehicle_type: int | None = None  # MAV_TYPE of its heartbeat
    at: dict[str, float] = dataclasses.field(default_factory=dict)  # kind -> monotonic time
    flown_landed: bool = False  # a landed state in the air was reported
    flown_armed: bool = False  # armed was reported (what counts without landed states)

    def fresh(self, kind: str, now: float, within: float) -> bool:
        """Whether ``kind`` arrived in the last ``within`` seconds."""
        return now - self.at.get(kind, -math.inf) <= within

    @property
    def last(self) -> float:
        """When anything last arrived."""
        return max(self.at.values(), default=-math.inf)

    @property
    def flown(self) -> bool:
        """Whether it has been in the air (armed on the ground is not flying)."""
        if self.landed_state is not None and self.landed_state != "UNKNOWN":
            return self.flown_landed
        return self.flown_armed

    @property
    def airborne(self) -> bool | None:
        """In the air (from the landed state, else the armed state; ``None``: unknown)."""
        if self.landed_state is not None and self.landed_state != "UNKNOWN":
            return self.landed_state in AIRBORNE_STATES
        return self.armed


def fleet_mode(state: VehicleState, near_home: bool | None) -> str:
    """The :data:`~swarmsearch.vehicles.protocol.MODES` entry a vehicle's telemetry means.

    On the ground after having flown (or disarmed there in a mission or return mode,
    how a flight ends that was not watched, e.g. during a server restart): ``landed``
    within ``home_radius`` of the source, else ``depleted`` (down away from home, out of
    the mission; with no position known, ``landed`` only if it was last seen near home).
    Mission and takeoff modes fly the mission, return and land modes return, hold is
    hold; any other mode (manual,
    position, offboard, ...) in the air counts as ``hold`` (flying, but not our
    mission), on the ground as ``idle``.
    """
    airborne = state.airborne
    mode = FLIGHT_MODES.get(state.flight_mode or "")
    # disarmed on the ground in a mission or return mode: a flight ended by landing, even
    # one not seen (a restart while it flew); before a flight it is in neither mode
    ended = state.armed is False and mode in ("mission", "rtl")
    if airborne is False and (state.flown or ended):
        return "landed" if near_home else "depleted"
    if mode is not None:
        return mode
    return "hold" if airborne else "idle"


def holds_at_end(route: Sequence[int], source: int) -> bool:
    """Whether a route ends away from the source: the vehicle is to hold over its last
    node (a UAV sent to a sighting), as the simulator does, not to return home."""
    return bool(route_nodes(route, source)) and int(route[-1]) != source


def route_nodes(route: Sequence[int], source: int) -> list[int]:
    """The waypoint nodes of a route: without the source at either end."""
    nodes = [int(v) for v in route]
    while nodes and nodes[0] == source:
        nodes.pop(0)
    while nodes and nodes[-1] == source:
        nodes.pop()
    return nodes


@dataclasses.dataclass
class Flown:
    """The mission a link uploaded: what its items are and what has been reached."""

    seqs: list[int]  # item seq of each node
    nodes: list[int]
    total: int  # items in all (the vehicle's mission count)
    first: int  # the item made current after the upload
    rtl: int  # seq of the final RTL item
    coords: np.ndarray  # (len(nodes), 2) instance metres of each node
    reached: set[int] = dataclasses.field(default_factory=set)  # indices into nodes
    hold: bool = False  # the last item loiters over the last node (a route away from home)
    set_ok: bool = False  # the vehicle accepted ``first`` as its current item
    confirmed: bool = False  # since then MISSION_CURRENT showed our start: its index is ours

    def remaining(self) -> list[int]:
        """Nodes not reached yet, in route order (after the last one reached)."""
        last = max(self.reached, default=-1)
        return self.nodes[last + 1 :]


def route_mission(
    instance: Instance,
    uav: int,
    nodes: Sequence[int],
    takeoff: bool,
    ardupilot: bool,
    origin: tuple[float, float] | None = None,
    hold: bool = False,
) -> tuple[list[Any], list[int]]:
    """The mission items flying ``nodes`` and the item ``seq`` of each node.

    The items are :func:`~swarmsearch.vehicles.mission.uav_mission`'s (one definition of
    a UAV's mission for exports and uploads) for a tour ``[source, *nodes, source]``
    with the planned cruise speed (:func:`~swarmsearch.export._common.speed_item`) and
    the via-points of legs routed around no-fly zones as plain waypoints (no node's
    ``seq``); without ``takeoff`` the takeoff item is dropped (the vehicle is airborne),
    and the leg to the first node is routed from ``origin`` (the UAV's position, local
    metres) instead of from the launch point; with ``ardupilot`` the home item comes
    first (ArduPilot's item 0 is home). With ``hold`` the mission ends loitering over
    the last node (``MAV_CMD_NAV_LOITER_UNLIM``, until told otherwise) instead of its
    return to launch.
    """
    from swarmsearch.geo import frame_of
    from swarmsearch.plan import Plan
    from swarmsearch.vehicles.mission import (
        MAV_CMD_NAV_LOITER_UNLIM,
        MAV_CMD_NAV_WAYPOINT,
        mission_points,
        uav_mission,
        with_home,
    )

    s = instance.source
    tours = [[s, s] for _ in range(instance.n_uavs)]
    tours[uav] = [s, *nodes, s]
    plan = Plan(instance, tours)
    items = uav_mission(plan, uav)
    visit = [bool(v) for v in mission_points(plan, uav)[1]]
    head, points, tail = items[:2], items[2:-1], items[-1:]  # takeoff, speed | points | RTL
    if not takeoff:
        head = head[1:]
        if origin is not None:  # from where the UAV is, not from the launch point
            first = visit.index(True)
            template = points[first]
            frame = frame_of(instance)
            via = instance.leg_route(origin, instance.coords[nodes[0]])
            lead = (
                [
                    dataclasses.replace(template, lon=float(lon), lat=float(lat), alt=float(alt))
                    for (lon, lat), alt in zip(
                        frame.to_lonlat(via), frame.heights(via), strict=True
                    )
                ]
                if len(via)
                else []
            )
            points, visit = lead + points[first:], [False] * len(lead) + visit[first:]
    if hold:  # the last node's waypoint, then loiter there (the route's way home cut off)
        last = len(visit) - 1 - visit[::-1].index(True)
        points, visit = points[: last + 1], visit[: last + 1]
        at = points[last]
        tail = [dataclasses.replace(at, command=MAV_CMD_NAV_LOITER_UNLIM, param1=0.0, param2=0.0)]
    items = [
        dataclasses.replace(it, seq=i, current=int(i == 0))
        for i, it in enumerate([*head, *points, *tail])
    ]
    if ardupilot:
        items = with_home(items, frame_of(instance))
    offset = len(items) - len(points) - len(tail)
    seqs = [offset + i for i, v in enumerate(visit) if v]
    assert len(seqs) == len(nodes)
    assert all(items[q].command == MAV_CMD_NAV_WAYPOINT for q in seqs)
    return items, seqs


#: Telemetry kinds kept as they come, each in the vehicle state's field of that name.
_PLAIN_TELEMETRY = frozenset(
    {"battery", "flight_mode", "landed_state", "armed", "gps_fix", "prearm", "vehicle_type"}
)
#: Largest speed (m/s) a ground velocity, an airspeed or a wind may have to be believed.
MAX_SPEED = 100.0
#: ``MAV_TYPE`` of vehicles that hover (multirotors, helicopters, VTOLs): their heading is
#: where the nose is turned, not the direction of the air velocity, and ArduPilot puts
#: the ground speed in ``VFR_HUD.airspeed`` without an airspeed sensor; so their heading
#: and airspeed are no air data (the wind then comes from their own estimate or tracks).
HOVERING_TYPES = frozenset({2, 3, 4, 13, 14, 15, *range(19, 26), 29, 35, 43, 47})


def air_value(kind: str, value: Any) -> Any:
    """``value`` of an air-data kind if finite and within bounds, else ``None``.

    ``velocity`` and ``wind`` are ``(north, east)`` m/s of at most :data:`MAX_SPEED`,
    ``airspeed`` is in ``[0, MAX_SPEED]`` m/s, ``heading`` in ``[0, 360]`` degrees
    (returned in ``[0, 360)``).
    """
    try:
        if kind in ("velocity", "wind"):
            north, east = (float(v) for v in value)
            ok = math.isfinite(north) and math.isfinite(east)
            return (north, east) if ok and math.hypot(north, east) <= MAX_SPEED else None
        number = float(value)
    except (TypeError, ValueError):
        return None
    if kind == "airspeed":
        return number if 0.0 <= number <= MAX_SPEED else None
    if kind == "heading":
        return number % 360.0 if 0.0 <= number <= 360.0 else None
    raise ValueError(f"not an air-data kind: {kind!r}")


#: Telemetry kinds checked by :func:`air_value` before they are kept.
_AIR_TELEMETRY = frozenset({"velocity", "heading", "airspeed", "wind"})


class _NoFreshTelemetry(SwarmSearchError):
    """A command found no fresh telemetry to decide on: it waits, it is not refused."""


class _Link:
    """One vehicle: its connection, telemetry cache and command worker."""

    def __init__(self, uav: int, url: str, fleet: MavlinkFleet, connect: Connect) -> None:
        self.uav = uav
        self.name = f"UAV {uav + 1}"
        self.url = url
        self.fleet = fleet
        self._connect = connect
        self.lock = threading.Lock()
        self.wake = threading.Condition(self.lock)  # a command came (or closing)
        self.heard = threading.Condition(self.lock)  # telemetry came, or a command
        self.state = VehicleState()
        self.vehicle: Autopilot | None = None
        # the command waiting: kind, route and (uploads) its items by (takeoff, ardupilot)
        self.pending: tuple[str, list[int], Missions] | None = None
        self.last_command: tuple[str, list[int], bool] | None = None
        self.fixes: collections.deque[tuple[float, float]] = collections.deque(maxlen=200)
        self.busy: str | None = None
        self.closed = False
        self.error: str | None = None
        self.intent: str | None = None  # the mode the last command leads to
        self.intent_until = math.inf
        self.attempted = threading.Event()  # the first connection attempt has ended
        self.connected = threading.Event()
        self.flown: Flown | None = None  # the mission uploaded by this link
        self.reached: list[int] = []  # nodes reached, not reported yet
        self.notices: list[Notice] = []  # not reported yet
        self.texts: collections.deque[tuple[float, int, str]] = collections.deque(maxlen=20)
        self.text_sent: dict[str, float] = {}
        self.refused_kinds: set[str] = set()  # air-data kinds once out of bounds (logged)
        self.asked = -math.inf  # when telemetry was last asked for
        self.connected_at = math.inf
        self.quiet_since: float | None = None  # no fresh position/battery since then
        self.quiet_alerted = False
        #: The command waiting for fresh telemetry (said once, then retried quietly).
        self._waiting: tuple[str, tuple[int, ...]] | None = None
        #: Last fresh position in the instance's metres (engine thread), to route from.
        self.last_xy: tuple[float, float] | None = None
        self.thread = threading.Thread(target=self._run, name=f"mavlink-uav{uav + 1}", daemon=True)
        self.thread.start()

    # -- commands (engine thread: never blocks on the vehicle) ---------------------------------
    def command(self, kind: str, route: Sequence[int] = ()) -> None:
        source = self.fleet.instance.source
        with self.lock:
            if self.closed:
                return
            nodes = route_nodes(route, source)
            hold = kind == "upload" and holds_at_end(route, source)
            under_way = self.pending is not None or self.busy is not None
            if (
                kind == "upload"
                and nodes
                and (
                    self._flying(nodes, hold)
                    or (under_way and self.last_command == (kind, nodes, hold))
                )
            ):
                logger.debug("%s: route unchanged, not uploaded again", self.name)
                return
        # the items, with and without takeoff, for either autopilot: built here, on the
        # engine's thread, since pyproj's transformers must not be shared across threads
        missions: Missions = {}
        if kind == "upload" and nodes:
            inst = self.fleet.instance
            for takeoff in (True, False):
                for ardupilot in (True, False):
                    missions[takeoff, ardupilot] = route_mission(
                        inst, self.uav, nodes, takeoff, ardupilot, self.last_xy, hold
                    )
        with self.lock:
            if self.closed:
                return
            replaced = self.pending
            self.last_command = (kind, nodes, hold)
            self.pending = (kind, [int(v) for v in route], missions)
            going_home = kind == "rtl" or not nodes
            self.intent = "hold" if kind == "hold" else "rtl" if going_home else "mission"
            self.intent_until = math.inf
            busy, vehicle = self.busy, self.vehicle
            self.wake.notify_all()
            self.heard.notify_all()
        if replaced is not None:
            logger.info("%s: %s superseded by %s before it was sent", self.name, replaced[0], kind)
        if busy == "upload" and vehicle is not None:
            vehicle.cancel_upload()  # the new command is what counts now

    def _unreported_reached_dropped(self, nodes: list[int]) -> list[int]:
        """``nodes`` without its leading nodes reached but not yet reported: the engine
        planned from the visits reported so far, so its route may still begin with nodes
        the vehicle has flown over since (on MAVSDK's thread); for the vehicle that route is
        the mission it is flying, and uploading it again would restart its leg."""
        unreported = set(self.reached)
        start = 0
        while start < len(nodes) and nodes[start] in unreported:
            start += 1
        return nodes[start:]

    def _flying(self, nodes: list[int], hold: bool) -> bool:
        """Whether the vehicle is flying our mission and has exactly ``nodes`` left, to
        end the same way (home, or holding over the last node)."""
        st = self.state
        return (
            self.flown is not None
            and self.flown.hold == hold
            and self.pending is None
            and self.busy is None
            and (FLIGHT_MODES.get(st.flight_mode or "") == "mission" or self.intent == "mission")
            and self._unreported_reached_dropped(nodes) == self.flown.remaining()
        )

    # -- worker thread -------------------------------------------------------------------------
    def _run(self) -> None:
        while not self.closed:
            if self.vehicle is None:
                if not self._try_connect():
                    with self.lock:
                        if not self.closed:
                            self.wake.wait(RETRY_DELAY)
                    continue
            self._housekeeping()
            with self.lock:
                if self.pending is None and not self.closed:
                    self.wake.wait(HOUSEKEEPING)
                if self.closed:
                    return
                if self.pending is None:
                    continue
                (kind, route, missions), self.pending = self.pending, None
                self.busy = kind
            ok = False
            began = time.monotonic()
            retry = False
            try:
                self._execute(kind, route, missions)
                self.error, ok = None, True
                self._waiting = None
            except _NoFreshTelemetry as err:
                # nothing was decided: keep the command until the vehicle reports (a newer
                # command replaces it); say so once, not at every try
                self.error = str(err)
                with self.lock:
                    if self.pending is None and not self.closed:
                        self.pending = (kind, route, missions)
                        retry = True
                first = self._waiting != (kind, tuple(route))
                self._waiting = (kind, tuple(route))
                if first:
                    logger.warning("%s (%s): %s waits: %s", self.name, self.url, kind, self.error)
                    with self.lock:
                        self.notices.append(
                            Notice("no_telemetry", f"{self.name}: {kind} waits: {self.error}")
                        )
                elif retry:
                    continue
            except SwarmSearchError as err:
                self.error = self._with_reason(str(err), began)
                logger.warning("%s (%s): %s failed: %s", self.name, self.url, kind, self.error)
            except Exception as err:  # a worker must survive whatever MAVSDK throws
                self.error = repr(err)
                logger.exception("%s (%s): %s failed", self.name, self.url, kind)
            finally:
                with self.lock:
                    self.busy = None
                    if not ok and self.pending is None:  # (superseded: the next one counts)
                        what = "mission start" if kind == "upload" else kind
                        self.notices.append(
                            Notice("refused", f"{self.name}: {what} failed: {self.error}")
                        )
                    if self.pending is None:  # else the next command's intent stands
                        if ok:
                            self.intent_until = time.monotonic() + INTENT_GRACE
                        else:
                            self.intent = None

    def _try_connect(self) -> bool:
        try:
            vehicle = self._connect(self.url, self.fleet.timeout)
        except SwarmSearchError as err:
            first = not self.attempted.is_set()
            self.error = str(err)
            self.attempted.set()
            (logger.warning if first else logger.debug)("%s: %s", self.name, err)
            return False
        with self.lock:
            if self.closed:
                vehicle.close()
                return False
            self.vehicle = vehicle
        self.connected_at = time.monotonic()
        vehicle.watch(self._on_telemetry)
        self.error = None
        self.connected.set()
        self.attempted.set()
        logger.info("%s: connected on %s (system %d)", self.name, self.url, vehicle.system_id)
        return True

    def _housekeeping(self) -> None:
        """Ask for telemetry while position or battery is not fresh; alert if it never comes."""
        now = time.monotonic()
        fleet = self.fleet
        with self.lock:
            st = self.state
            fresh = st.fresh("position", now, fleet.stale_after) and st.fresh(
                "battery", now, fleet.stale_after
            )
            if fresh:
                self.quiet_since, self.quiet_alerted = None, False
                return
            if self.quiet_since is None:
                self.quiet_since = now
            ask = now - self.asked >= max(fleet.stale_after, 1.0)
            alert = not self.quiet_alerted and now - self.quiet_since >= fleet.timeout
            heard = st.fresh("armed", now, fleet.stale_after)
            if alert and heard:
                self.quiet_alerted = True
                missing = [k for k in ("position", "battery") if not st.fresh(k, now, 1e9)]
                what = " and ".join(missing) or "fresh position and battery"
                if st.gps_fix is not None and st.gps_fix < 3 and "battery" not in missing:
                    hint = f"its GPS has no 3D fix (fix type {st.gps_fix})"
                else:
                    hint = "check the link and the stream settings"
                self.notices.append(
                    Notice(
                        "no_telemetry",
                        f"{self.name}: heartbeats but no {what} for {fleet.timeout:g} s after "
                        "asking for telemetry (MAV_CMD_SET_MESSAGE_INTERVAL"
                        + (", REQUEST_DATA_STREAM" if self._ardupilot() else "")
                        + f"): it cannot be planned; {hint}",
                    )
                )
            vehicle = self.vehicle
        if ask and vehicle is not None:
            self.asked = now
            try:
                vehicle.request_telemetry(fleet.rate)
            except Exception as err:  # MAVSDK refusing to send: try again next round
                logger.warning("%s: asking for telemetry failed: %s", self.name, err)

    def _ardupilot(self) -> bool:
        return bool(self.vehicle is not None and self.vehicle.is_ardupilot)

    def _wait(self, ready: Any, seconds: float) -> bool:
        """Wait up to ``seconds`` for ``ready()`` (called under the lock); ``False`` also
        when a newer command came. Telemetry keeps being asked for meanwhile."""
        deadline = time.monotonic() + seconds
        while True:
            with self.lock:
                if ready():
                    return True
                left = deadline - time.monotonic()
                if left <= 0 or self.closed or self.pending is not None:
                    return False
                self.heard.wait(min(left, 0.25))
            self._housekeeping()

    def _fresh_state(self) -> bool:
        """Fresh enough to decide: heartbeat (armed, mode), landed state (unless the
        vehicle sends none), and in the air a position."""
        now, within = time.monotonic(), self.fleet.stale_after
        st = self.state
        if not st.fresh("armed", now, within):
            return False
        if not st.fresh("landed_state", now, within) and (
            st.landed_state is not None or now - self.connected_at < within
        ):
            return False
        return st.airborne is False or st.fresh("position", now, within)

    def _readiness(self) -> list[str]:
        """What keeps the vehicle from flying now (empty: ready)."""
        st, now, within = self.state, time.monotonic(), self.fleet.stale_after
        problems = []
        if st.gps_fix is not None and st.gps_fix < 3:
            problems.append(f"no 3D GPS fix (fix type {st.gps_fix})")
        if st.prearm is False:
            problems.append("pre-arm checks failing")
        if not st.fresh("position", now, within):
            problems.append("no position")
        if not st.fresh("battery", now, within):
            problems.append("no battery reading")
        return problems

    def _with_reason(self, error: str, since: float) -> str:
        """``error`` with the autopilot's own words since ``since`` (waits briefly for them)."""
        self._wait(lambda: any(t >= since - 0.5 for t, _, _ in self.texts), 0.5)
        with self.lock:
            said = [text for t, sev, text in self.texts if t >= since - 0.5 and sev <= TEXT_NOTICE]
        return f"{error} (autopilot: {'; '.join(dict.fromkeys(said))})" if said else error

    def _execute(self, kind: str, route: list[int], missions: Missions) -> None:
        vehicle = self.vehicle
        assert vehicle is not None
        if not self._wait(self._fresh_state, self.fleet.timeout):
            if self.pending is not None or self.closed:
                return  # replaced by a newer command
            raise _NoFreshTelemetry(
                f"no fresh telemetry (heartbeat, landed state; in the air a position) within "
                f"{self.fleet.timeout:g} s: nothing decided, nothing sent yet"
            )
        nodes = route_nodes(route, self.fleet.instance.source)
        if kind == "rtl" or (kind == "upload" and not nodes):
            vehicle.return_to_launch()
            with self.lock:
                self.flown = None
        elif kind == "hold":
            vehicle.hold()
        elif kind == "upload":
            hold = holds_at_end(route, self.fleet.instance.source)
            self._fly(vehicle, nodes, missions, hold)

    def _fly(self, vehicle: Autopilot, nodes: list[int], missions: Missions, hold: bool) -> None:
        with self.lock:
            airborne = bool(self.state.airborne)
        if not airborne:
            if not self._wait(lambda: not self._readiness(), self.fleet.ready_timeout):
                if self.pending is not None or self.closed:
                    return
                with self.lock:
                    problems = self._readiness()
                    said = [t for _, sev, t in self.texts if sev <= TEXT_NOTICE][-3:]
                words = f" (autopilot: {'; '.join(said)})" if said else ""
                raise SwarmSearchError(
                    f"not ready to fly after {self.fleet.ready_timeout:g} s: "
                    f"{', '.join(problems)}{words}; not armed"
                )
        inst = self.fleet.instance
        items, seqs = missions[not airborne, vehicle.is_ardupilot]
        rtl = len(items) - 1
        first = 1 if vehicle.is_ardupilot else 0  # the first item after home: takeoff or speed
        flown = Flown(seqs, nodes, len(items), first, rtl, inst.coords[nodes], hold=hold)
        with self.lock:  # the old mission's progress no longer counts
            previous, self.flown = self.flown, None
            self.fixes.clear()
        try:
            vehicle.upload_mission(items)
        except SwarmSearchError:
            with self.lock:  # a failed upload leaves the vehicle its old mission
                self.flown = previous
            raise
        with self.lock:
            self.flown = flown
        vehicle.set_current_item(flown.first)
        with self.lock:
            flown.set_ok = True
            # Progress is reported on change only, and the vehicle's index may already have
            # moved on (to ``first``, then past a speed item to the first waypoint) before
            # the acknowledgement got here: the latest index decides as a new report would,
            # or no report until the next waypoint could confirm this mission.
            if self.state.current is not None:
                self._progress(*self.state.current)
        armed_here = False
        try:
            if self.fleet.arm and not airborne and not self.state.armed:
                vehicle.arm()
                armed_here = True
            vehicle.start_mission()
        except SwarmSearchError:
            with self.lock:
                still_down = self.state.airborne is not True
            if still_down and (armed_here or self.state.armed):
                try:
                    vehicle.disarm()
                    logger.info("%s: disarmed again on the ground", self.name)
                except SwarmSearchError as err:
                    logger.warning("%s: could not disarm: %s", self.name, err)
            raise

    # -- telemetry (MAVSDK's threads) -----------------------------------------------------------
    def _on_telemetry(self, kind: str, value: Any) -> None:
        """Keep the latest value; note visits from evidence; pass the autopilot's texts on."""
        now = time.monotonic()
        if kind in _AIR_TELEMETRY:
            checked = air_value(kind, value)
            if checked is None:  # out of bounds: not kept, so it goes stale (unknown)
                if kind not in self.refused_kinds:
                    self.refused_kinds.add(kind)
                    logger.warning("%s: %s %r out of bounds, ignored", self.name, kind, value)
                return
            value = checked
        with self.lock:
            st = self.state
            st.at[kind] = now
            if kind == "position":
                st.lat, st.lon, st.alt = value
                if self.flown is not None:
                    self.fixes.append((st.lat, st.lon))
            elif kind in _PLAIN_TELEMETRY or kind in _AIR_TELEMETRY:
                setattr(st, kind, value)
            elif kind == "current":
                st.current = value
                self._progress(*value)
            elif kind == "reached":
                self._reached_item(value)
            elif kind == "status_text":
                self._status_text(now, *value)
            st.flown_landed |= st.landed_state in AIRBORNE_STATES
            st.flown_armed |= bool(st.armed)
            self.heard.notify_all()

    def _mark(self, index: int, why: str) -> None:
        f = self.flown
        assert f is not None
        if index in f.reached:
            return
        f.reached.add(index)
        self.reached.append(f.nodes[index])
        logger.debug("%s: node %d reached (%s)", self.name, f.nodes[index], why)

    def _near_waypoints(self) -> None:
        """Nodes of the mission flown that positions received came close to (under the lock,
        on the engine's thread: pyproj must not run on MAVSDK's)."""
        f, fixes = self.flown, list(self.fixes)
        self.fixes.clear()
        if f is None or not fixes or not f.nodes:
            return
        lat, lon = np.array(fixes).T
        xy = self.fleet.frame.from_lonlat(np.column_stack([lon, lat]))
        d = np.hypot(f.coords[None, :, 0] - xy[:, None, 0], f.coords[None, :, 1] - xy[:, None, 1])
        for j in range(len(fixes)):
            for i in np.flatnonzero(d[j] <= self.fleet.reach_radius):
                self._mark(int(i), "position")

    def _ours(self, total: int) -> bool:
        f = self.flown
        return f is not None and (total <= 0 or total == f.total)

    def _progress(self, current: int, total: int) -> None:
        f = self.flown
        if f is None or not self._ours(total):
            return
        if not f.confirmed:  # from the start we set on, the index is ours
            f.confirmed = f.set_ok and f.first <= current <= f.seqs[0]
            if not f.confirmed:
                return
        for i, seq in enumerate(f.seqs):
            if f.first <= seq < current:
                self._mark(i, "mission progress")

    def _reached_item(self, seq: int) -> None:
        f = self.flown
        if f is None or not f.confirmed or seq not in f.seqs:
            return
        self._mark(f.seqs.index(seq), "MISSION_ITEM_REACHED")

    def _status_text(self, now: float, severity: int, text: str) -> None:
        self.texts.append((now, severity, text))
        if severity > TEXT_NOTICE:
            logger.info("%s says: %s", self.name, text)
            return
        if now - self.text_sent.get(text, -math.inf) < TEXT_REPEAT:
            return
        self.text_sent[text] = now
        logger.warning("%s says: %s", self.name, text)
        self.notices.append(Notice("autopilot", f"{self.name}: {text}"))

    # -- reading -------------------------------------------------------------------------------
    def report(
        self, now: float
    ) -> tuple[VehicleState, list[int], list[Notice], str | None, str | None] | None:
        """The latest state, the nodes reached and the notices since the last report, the
        commanded mode still to be shown (if any) and, on the route's own last item, the
        mode its end means (``rtl``, or ``hold`` over the last node; else ``None``).

        The end is judged with the nodes reached taken at the same moment, under the
        lock: judged after it, progress from MAVSDK's thread in between (the last node
        reached, the RTL item current) said "returning" while that node's visit was still
        to be reported, and the engine took it for a UAV returning early on its own.

        ``None`` if nothing was heard for ``stale_after`` s, unless the link, connected,
        has a command under way (its mode is what the command leads to: the engine must
        not take a vehicle it just started for finished) or notices to deliver.
        """
        with self.lock:
            st = self.state
            heard = now - st.last <= self.fleet.stale_after
            commanding = self.busy is not None or self.pending is not None
            if not heard and not (self.vehicle is not None and (commanding or self.notices)):
                return None
            self._near_waypoints()
            reached, self.reached = self.reached, []
            notices, self.notices = self.notices, []
            if self.intent is not None and now > self.intent_until:
                self.intent = None
            f = self.flown
            end = ("hold" if f.hold else "rtl") if f is not None and self._final_leg(st) else None
            return dataclasses.replace(st, at=dict(st.at)), reached, notices, self.intent, end

    def _final_leg(self, st: VehicleState) -> bool:
        """Whether the vehicle is flying the route's own last item (its RTL, or the
        loiter over the last node of a route that holds at its end); under the lock."""
        f = self.flown
        if f is None or FLIGHT_MODES.get(st.flight_mode or "") != "mission":
            return False
        on_rtl = f.confirmed and st.current is not None and st.current[0] >= f.rtl
        return on_rtl or (bool(f.nodes) and len(f.reached) == len(f.nodes))

    def shown(self, mode: str) -> None:
        """The vehicle reports ``mode``: a command leading to it has taken effect."""
        with self.lock:
            if self.intent == mode and self.busy is None and self.pending is None:
                self.intent = None

    def close(self) -> None:
        with self.lock:
            self.closed = True
            self.pending = None
            vehicle = self.vehicle
            self.wake.notify_all()
            self.heard.notify_all()
        if vehicle is not None:
            vehicle.cancel_upload()
        self.thread.join(self.fleet.timeout + 2.0)
        with self.lock:
            vehicle, self.vehicle = self.vehicle, None
        if vehicle is not None:
            vehicle.close()


def _default_connect(url: str, timeout: float) -> Autopilot:
    from swarmsearch.vehicles.mavsdk_link import MavsdkVehicle

    return MavsdkVehicle(url, timeout)  # mypy: MavsdkVehicle implements Autopilot


class MavlinkFleet:
    """Real vehicles over MAVLink (MAVSDK), one connection URL per UAV.

    Parameters
    ----------
    instance
        The mission's instance; it must have a geographic frame (``geojson`` missions).
    options
        ``connections``: one MAVSDK connection URL per UAV of the instance, in UAV order
        (a list, or an object keyed by UAV index), e.g. ``["udpin://0.0.0.0:14541",
        "udpin://0.0.0.0:14542"]``. Optional (see :data:`DEFAULTS`): ``timeout`` (s,
        default 10: heartbeat wait, every transfer/command, and the wait for fresh
        telemetry before a command), ``stale_after`` (s, default 3: older values are
        unknown; a vehicle silent that long is not reported, so the engine declares it
        lost after its ``lost_after``), ``arm`` (default true: arm a vehicle on the
        ground before starting its mission), ``home_radius`` (m, default 15: a vehicle
        that lands this close to the source is home, further away it is ``depleted``),
        ``reach_radius`` (m, default 5: a position this close to a waypoint is a visit),
        ``ready_timeout`` (s, default 30: wait for the pre-flight checks) and ``rate``
        (Hz, default 4: telemetry rate asked for).
    wait
        Wait for every vehicle to answer (up to ``timeout``) and raise a
        :class:`SwarmSearchError` naming those that did not; without it (a restart)
        vehicles connect in the background and commands wait for them.
    connect
        ``connect(url, timeout)`` returning a connected autopilot (for tests of other
        transports; default :class:`swarmsearch.vehicles.mavsdk_link.MavsdkVehicle`).

    Raises
    ------
    UnsupportedError
        If the instance has no geographic frame or MAVSDK is not installed.
    SwarmSearchError
        For bad options, or (with ``wait``) vehicles that do not answer.
    """

    kind = "mavlink"

    def __init__(
        self,
        instance: Instance,
        options: Mapping[str, Any] | None = None,
        *,
        wait: bool = True,
        connect: Connect | None = None,
    ) -> None:
        opts = dict(options or {})
        unknown = sorted(set(opts) - {"connections", *DEFAULTS})
        if unknown:
            known = ", ".join(["connections", *DEFAULTS])
            raise SwarmSearchError(f"mavlink: unknown option {unknown[0]!r} (known: {known})")
        try:
            from swarmsearch.geo import frame_of

            self.frame = frame_of(instance)
        except ImportError as err:
            raise UnsupportedError(f"fleet 'mavlink' needs swarmsearch.geo ({err})") from None
        except SwarmSearchError as err:
            raise UnsupportedError(
                "fleet 'mavlink' needs a geographic instance (a mission made from a "
                f"'geojson' search area, or an instance with a frame): {err}"
            ) from None
        if connect is None:
            from swarmsearch.vehicles.mavsdk_link import _mavsdk

            try:
                _mavsdk()
            except SwarmSearchError as err:
                raise UnsupportedError(f"fleet 'mavlink': {err}") from None
            connect = _default_connect
        self.instance = instance
        self.connections = _connections(opts.get("connections"), instance.n_uavs)
        self.timeout = _positive(opts, "timeout")
        self.stale_after = _positive(opts, "stale_after")
        self.home_radius = _positive(opts, "home_radius")
        self.reach_radius = _positive(opts, "reach_radius")
        self.ready_timeout = _positive(opts, "ready_timeout")
        self.rate = _positive(opts, "rate")
        if self.rate > 50:
            raise SwarmSearchError(f"mavlink: rate must be at most 50 Hz, got {self.rate}")
        self.arm = opts.get("arm", DEFAULTS["arm"])
        if not isinstance(self.arm, bool):
            raise SwarmSearchError(f"mavlink: arm must be true or false, got {self.arm!r}")
        self.capacities = [float(b) for b in instance.budgets]
        self.links = [_Link(k, url, self, connect) for k, url in enumerate(self.connections)]
        if wait:
            self._wait_connected()

    def _wait_connected(self) -> None:
        deadline = time.monotonic() + self.timeout + 2.0
        for link in self.links:
            link.attempted.wait(max(deadline - time.monotonic(), 0.0))
        missing = [link for link in self.links if not link.connected.is_set()]
        if missing:
            self.close()
            why = "; ".join(
                f"{link.name} ({link.url}): {link.error or 'no answer'}" for link in missing
            )
            raise SwarmSearchError(f"mavlink: {why}")

    def to_xy(self, lat: float, lon: float) -> tuple[float, float]:
        """Instance metres of a WGS 84 position."""
        x, y = self.frame.from_lonlat(np.array([[lon, lat]]))[0]
        return float(x), float(y)

    def axes(self, lat: float, lon: float) -> np.ndarray:
        """:func:`frame_axes` of the instance's frame at a position."""
        return frame_axes(self.frame, lat, lon)

    # -- commands ------------------------------------------------------------------------------
    def _link(self, uav: int) -> _Link:
        if not 0 <= uav < len(self.links):
            raise SwarmSearchError(f"unknown UAV {uav + 1} (UAVs 1..{len(self.links)})")
        return self.links[uav]

    def upload(self, uav: int, route: Sequence[int]) -> None:
        """Fly ``route`` (in the background; not sent again if the vehicle flies it already)."""
        self._link(uav).command("upload", route)

    def hold(self, uav: int) -> None:
        """Command hold / loiter (in the background)."""
        self._link(uav).command("hold")

    def rtl(self, uav: int) -> None:
        """Command return to launch (in the background)."""
        self._link(uav).command("rtl")

    def inject(self, fault: Mapping[str, Any]) -> dict[str, Any]:
        raise UnsupportedError(
            "faults can only be injected into the simulated fleet (fleet 'sim'); "
            "real vehicles make their own"
        )

    def now(self) -> float:
        """Wall-clock seconds: real vehicles fly in real time, and so does the mission clock."""
        return time.time()

    # -- telemetry -----------------------------------------------------------------------------
    def advance(self, dt: float) -> list[Telemetry]:
        """The latest telemetry of every vehicle heard from in the last ``stale_after`` s.

        ``dt`` is ignored: real vehicles fly in real time. Position and battery are
        ``None`` unless fresh; reached nodes and notices are reported once.
        """
        now = time.monotonic()
        sx, sy = (float(c) for c in self.instance.coords[self.instance.source])
        out = []
        for link in self.links:
            got = link.report(now)
            if got is None:
                continue
            st, reached, notices, intent, end = got
            x: float | None = None
            y: float | None = None
            if st.lat is not None and st.lon is not None:
                px, py = self.to_xy(st.lat, st.lon)
                near: bool | None = math.hypot(px - sx, py - sy) <= self.home_radius
                if st.fresh("position", now, self.stale_after):
                    x, y = px, py
                    link.last_xy = (px, py)
            else:
                near = None
            battery = st.battery if st.fresh("battery", now, self.stale_after) else None
            mode: str | None = fleet_mode(st, near)
            if mode == "mission" and end is not None:
                mode = end  # the route's own end: its return home, or holding over the last node
            # down only because it sits disarmed in a mission or return mode (a flight
            # before this link's time, e.g. the last mission): a command just given to it
            # (a new mission's start) is what counts, not that old flight's end
            before_us = mode in ("landed", "depleted") and not st.flown
            if intent is not None and (mode not in ("landed", "depleted") or before_us):
                if mode == intent:
                    link.shown(mode)
                mode = intent
            elif st.flight_mode is None and st.airborne is None:
                # just connected (a server restart while it flies): positions can come
                # before its heartbeat's mode and its landed state; "idle" would be a guess
                mode = None
            tel = Telemetry(
                link.uav, x, y, battery, self.capacities[link.uav], mode, reached, notices
            )
            if st.lat is not None and st.lon is not None and st.airborne:
                self._air_data(tel, st, now)  # on the ground they say nothing of the wind
            out.append(tel)
        return out

    def _air_data(self, tel: Telemetry, st: VehicleState, now: float) -> None:
        """Fill ``tel``'s velocity, airspeed, heading and wind (each if fresh), converted
        from north/east at the vehicle into the instance's frame (in the air only)."""
        assert st.lat is not None and st.lon is not None
        fresh = {k for k in _AIR_TELEMETRY if st.fresh(k, now, self.stale_after)}
        if not fresh:
            return
        axes = self.axes(st.lat, st.lon)

        def frame(vector: tuple[float, float]) -> tuple[float, float]:
            x, y = np.asarray(vector) @ axes
            return float(x), float(y)

        if "velocity" in fresh and st.velocity is not None:
            tel.velocity = frame(st.velocity)
        if "wind" in fresh and st.wind is not None:
            tel.wind = frame(st.wind)
        if st.vehicle_type is None or st.vehicle_type in HOVERING_TYPES:
            return  # its heading and airspeed are no air data (see HOVERING_TYPES)
        if "airspeed" in fresh:
            tel.airspeed = st.airspeed
        if "heading" in fresh and st.heading is not None:
            h = math.radians(st.heading)
            ux, uy = frame((math.cos(h), math.sin(h)))
            tel.heading = math.degrees(math.atan2(ux, uy)) % 360.0

    def status(self) -> list[dict[str, Any]]:
        """Per vehicle: URL, whether connected, command in progress, last error."""
        return [
            {
                "uav": link.uav,
                "url": link.url,
                "connected": link.connected.is_set(),
                "busy": link.busy,
                "error": link.error,
            }
            for link in self.links
        ]

    # -- persistence ---------------------------------------------------------------------------
    def snapshot(self) -> dict[str, Any]:
        """The options: :func:`~swarmsearch.c2.fleet.restore_fleet` reconnects with them."""
        return {
            "connections": list(self.connections),
            "timeout": self.timeout,
            "stale_after": self.stale_after,
            "arm": self.arm,
            "home_radius": self.home_radius,
            "reach_radius": self.reach_radius,
            "ready_timeout": self.ready_timeout,
            "rate": self.rate,
        }

    @classmethod
    def restore(cls, instance: Instance, state: Mapping[str, Any]) -> MavlinkFleet:
        """Reconnect after a restart (in the background: vehicles may be out of range)."""
        return cls(instance, state, wait=False)

    def close(self) -> None:
        """Stop the workers and release every connection (idempotent)."""
        for link in self.links:
            link.close()


def frame_axes(frame: Any, lat: float, lon: float) -> np.ndarray:
    """Unit vectors of true north and east at a position, in a geographic frame's metres.

    Rows ``(north, east)``: a vector given north/east there (a velocity, a wind, a
    heading) is ``(n, e) @ axes`` in the frame's metres, converted as positions are (the
    projection's directions at that point, from 10 m steps; ``frame`` is a
    :class:`swarmsearch.geo.GeoFrame`).
    """
    step = math.degrees(10.0 / 6378137.0)
    lonlat = [[lon, lat], [lon, lat + step], [lon + step / math.cos(math.radians(lat)), lat]]
    p, north, east = frame.from_lonlat(np.array(lonlat))
    rows = np.array([north - p, east - p])
    return np.asarray(rows / np.linalg.norm(rows, axis=1, keepdims=True))


def _connections(value: Any, n_uavs: int) -> list[str]:
    if isinstance(value, Mapping):
        try:
            by_uav = {int(k): v for k, v in value.items()}
        except (TypeError, ValueError):
            raise SwarmSearchError("mavlink: connections keys must be UAV indices") from None
        if sorted(by_uav) != list(range(n_uavs)):
            raise SwarmSearchError(
                f"mavlink: connections must name UAVs 0..{n_uavs - 1}, got {sorted(by_uav)}"
            )
        value = [by_uav[k] for k in range(n_uavs)]
    if not isinstance(value, list) or not all(isinstance(u, str) and u for u in value):
        raise SwarmSearchError(
            "mavlink: 'connections' must be a list of MAVSDK connection URLs, one per UAV "
            '(e.g. ["udpin://0.0.0.0:14541"])'
        )
    if len(value) != n_uavs:
        raise SwarmSearchError(
            f"mavlink: {len(value)} connections for {n_uavs} UAVs (one URL per UAV)"
        )
    if len(set(value)) != len(value):
        raise SwarmSearchError("mavlink: every UAV needs its own connection URL")
    return list(value)


def _positive(opts: Mapping[str, Any], key: str) -> float:
    value = opts.get(key, DEFAULTS[key])
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SwarmSearchError(f"mavlink: {key} must be a number, got {value!r}")
    if not (value > 0 and math.isfinite(value)):
        raise SwarmSearchError(f"mavlink: {key} must be positive, got {value}")
    return float(value)
