"""MAVLink vehicles behind the :class:`~swarmsearch.c2.fleet.Fleet` interface.

Each UAV of the mission is one vehicle on its own MAVSDK connection URL. Nothing here
simulates: :meth:`MavlinkFleet.advance` reports the latest telemetry each vehicle sent
(position, battery, flight mode, landed / armed state, mission progress), and the
commands the engine gives (:meth:`~MavlinkFleet.upload`, :meth:`~MavlinkFleet.hold`,
:meth:`~MavlinkFleet.rtl`) are handed to a per-vehicle worker thread, so the engine
never waits for a radio link.

* Telemetry arrives through MAVSDK's synchronous callbacks (the native binding calls
  them on its own threads) into a small per-vehicle cache guarded by a lock.
* A worker thread per vehicle connects (and keeps retrying until it does), then runs
  the latest command: a newer command replaces one still waiting and cancels a mission
  upload in progress. Failures are logged; the engine finds out from telemetry (a
  vehicle that does not fly its mission reports a mode other than ``mission``).
* ``upload`` turns the route into the same MAVLink mission as the exports and the
  ``upload`` command (:func:`swarmsearch.vehicles.mission.uav_mission`: takeoff,
  waypoints at the frame's altitude, RTL; the takeoff is left out when the vehicle is
  already airborne, and ArduPilot gets its home item first), uploads it, arms a
  vehicle on the ground (option ``arm``) and starts the mission.
* Mission progress (``MISSION_CURRENT``) says which item is being flown to: every
  waypoint item before it has been reached, so its node is reported once in
  :attr:`~swarmsearch.c2.fleet.Telemetry.reached`.
* From a command until the vehicle's flight mode shows it (or :data:`INTENT_GRACE`
  seconds after the vehicle accepted it) the mode the command leads to is reported:
  the engine must not take a vehicle it just started for idle (and end the mission),
  nor one it just sent home for flying (and give it a route again). A refused command
  ends this at once.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from swarmsearch.c2.fleet import Telemetry
from swarmsearch.errors import SwarmSearchError, UnsupportedError
from swarmsearch.instance import Instance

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
    "timeout": 10.0,  # s: heartbeat wait when connecting, and each transfer / command
    "stale_after": 3.0,  # s of silence after which a vehicle is no longer reported
    "arm": True,  # arm a vehicle on the ground before starting its mission
    "home_radius": 15.0,  # m: landed this close to the source counts as home
}
#: Seconds between two connection attempts of a vehicle that did not answer.
RETRY_DELAY = 1.0
#: Seconds after a command was accepted during which the mode it leads to is reported
#: until the vehicle's own flight mode (heartbeat, about 1 Hz) shows it.
INTENT_GRACE = 5.0

Connect = Callable[[str, float], Any]


@dataclasses.dataclass
class VehicleState:
    """The latest telemetry of one vehicle (``None``: not reported yet)."""

    lat: float | None = None
    lon: float | None = None
    alt: float | None = None
    battery: float | None = None
    flight_mode: str | None = None
    landed_state: str | None = None
    armed: bool | None = None
    progress: tuple[int, int] | None = None
    last: float = -math.inf
    flown_landed: bool = False  # a landed state in the air was reported
    flown_armed: bool = False  # armed was reported (what counts without landed states)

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


def fleet_mode(state: VehicleState, near_home: bool) -> str:
    """The :data:`~swarmsearch.c2.fleet.MODES` entry a vehicle's telemetry means.

    On the ground after having flown: ``landed`` within ``home_radius`` of the source,
    else ``depleted`` (down away from home, out of the mission). Mission and takeoff
    modes fly the mission, return and land modes return, hold is hold; any other mode
    (manual, position, offboard, ...) in the air counts as ``hold`` (flying, but not
    our mission), on the ground as ``idle``.
    """
    airborne = state.airborne
    if airborne is False and state.flown:
        return "landed" if near_home else "depleted"
    mode = FLIGHT_MODES.get(state.flight_mode or "")
    if mode is not None:
        return mode
    return "hold" if airborne else "idle"


def route_nodes(route: Sequence[int], source: int) -> list[int]:
    """The waypoint nodes of a route: without the source at either end."""
    nodes = [int(v) for v in route]
    while nodes and nodes[0] == source:
        nodes.pop(0)
    while nodes and nodes[-1] == source:
        nodes.pop()
    return nodes


def route_mission(
    instance: Instance, uav: int, nodes: Sequence[int], takeoff: bool, ardupilot: bool
) -> tuple[list[Any], list[int]]:
    """The mission items flying ``nodes`` and the item ``seq`` of each node.

    The items are :func:`~swarmsearch.vehicles.mission.uav_mission`'s (one definition of
    a UAV's mission for exports and uploads) for a tour ``[source, *nodes, source]``;
    without ``takeoff`` the takeoff item is dropped (the vehicle is airborne), with
    ``ardupilot`` the home item comes first.
    """
    from swarmsearch.geo import frame_of
    from swarmsearch.plan import Plan
    from swarmsearch.vehicles.mission import MAV_CMD_NAV_WAYPOINT, uav_mission, with_home

    s = instance.source
    tours = [[s, s] for _ in range(instance.n_uavs)]
    tours[uav] = [s, *nodes, s]
    items = uav_mission(Plan(instance, tours), uav)
    if not takeoff:
        items = [
            dataclasses.replace(it, seq=i, current=int(i == 0)) for i, it in enumerate(items[1:])
        ]
    if ardupilot:
        items = with_home(items, frame_of(instance))
    waypoints = [it.seq for it in items if it.command == MAV_CMD_NAV_WAYPOINT]
    return items, waypoints[len(waypoints) - len(nodes) :]


class _Link:
    """One vehicle: its connection, telemetry cache and command worker."""

    def __init__(self, uav: int, url: str, fleet: MavlinkFleet, connect: Connect) -> None:
        self.uav = uav
        self.url = url
        self.fleet = fleet
        self._connect = connect
        self.lock = threading.Lock()
        self.wake = threading.Condition(self.lock)
        self.state = VehicleState()
        self.vehicle: Any = None
        self.pending: tuple[str, list[int]] | None = None
        self.busy: str | None = None
        self.closed = False
        self.error: str | None = None
        self.intent: str | None = None  # the mode the last command leads to
        self.intent_until = math.inf
        self.attempted = threading.Event()  # the first connection attempt has ended
        self.connected = threading.Event()
        # the mission flown: item seq of each node, items in all, nodes reported reached
        self.mission: list[tuple[int, int]] = []
        self.mission_total = 0
        self.reported = 0
        self.reached: list[int] = []
        self.thread = threading.Thread(target=self._run, name=f"mavlink-uav{uav}", daemon=True)
        self.thread.start()

    # -- commands (engine thread: never blocks on the vehicle) ---------------------------------
    def command(self, kind: str, route: Sequence[int] = ()) -> None:
        with self.lock:
            if self.closed:
                return
            replaced = self.pending
            self.pending = (kind, [int(v) for v in route])
            going_home = kind == "rtl" or not route_nodes(route, self.fleet.instance.source)
            self.intent = "hold" if kind == "hold" else "rtl" if going_home else "mission"
            self.intent_until = math.inf
            busy, vehicle = self.busy, self.vehicle
            self.wake.notify_all()
        if replaced is not None:
            logger.info(
                "UAV %d: %s superseded by %s before it was sent", self.uav, replaced[0], kind
            )
        if busy == "upload" and vehicle is not None:
            vehicle.cancel_upload()  # the new command is what counts now

    # -- worker thread -------------------------------------------------------------------------
    def _run(self) -> None:
        while not self.closed:
            if self.vehicle is None:
                if not self._try_connect():
                    with self.lock:
                        if not self.closed:
                            self.wake.wait(RETRY_DELAY)
                continue
            with self.lock:
                while self.pending is None and not self.closed:
                    self.wake.wait()
                if self.closed:
                    return
                assert self.pending is not None
                (kind, route), self.pending = self.pending, None
                self.busy = kind
            ok = False
            try:
                self._execute(kind, route)
                self.error, ok = None, True
            except SwarmSearchError as err:
                self.error = str(err)
                logger.warning("UAV %d (%s): %s failed: %s", self.uav, self.url, kind, err)
            except Exception as err:  # a worker must survive whatever MAVSDK throws
                self.error = repr(err)
                logger.exception("UAV %d (%s): %s failed", self.uav, self.url, kind)
            finally:
                with self.lock:
                    self.busy = None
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
            (logger.warning if first else logger.debug)("UAV %d: %s", self.uav, err)
            return False
        with self.lock:
            if self.closed:
                vehicle.close()
                return False
            self.vehicle = vehicle
        vehicle.watch(self._on_telemetry)
        self.error = None
        self.connected.set()
        self.attempted.set()
        logger.info("UAV %d: connected on %s (system %d)", self.uav, self.url, vehicle.system_id)
        return True

    def _execute(self, kind: str, route: list[int]) -> None:
        vehicle = self.vehicle
        nodes = route_nodes(route, self.fleet.instance.source)
        if kind == "rtl" or (kind == "upload" and not nodes):
            with self.lock:
                self.mission, self.mission_total = [], 0
            vehicle.return_to_launch()
        elif kind == "hold":
            vehicle.hold()
        elif kind == "upload":
            with self.lock:
                airborne = bool(self.state.airborne)
                armed = self.state.armed
            items, seqs = route_mission(
                self.fleet.instance, self.uav, nodes, not airborne, bool(vehicle.is_ardupilot)
            )
            with self.lock:  # the old mission's progress no longer counts
                self.mission, self.mission_total = [], 0
            vehicle.upload_mission(items)
            with self.lock:
                self.mission = list(zip(seqs, nodes, strict=True))
                self.mission_total, self.reported, self.state.progress = len(items), 0, None
            if self.fleet.arm and not airborne and not armed:
                vehicle.arm()
            if airborne:  # a re-upload in flight: fly the new mission from its first node
                try:
                    vehicle.set_current_item(seqs[0])
                except SwarmSearchError as err:
                    logger.warning("UAV %d: %s (the vehicle may skip new items)", self.uav, err)
            vehicle.start_mission()

    def _on_telemetry(self, kind: str, value: Any) -> None:
        """MAVSDK's thread: keep the latest value (and note reached waypoints)."""
        with self.lock:
            st = self.state
            st.last = time.monotonic()
            if kind == "position":
                st.lat, st.lon, st.alt = value
            elif kind == "battery":
                st.battery = value
            elif kind == "flight_mode":
                st.flight_mode = value
            elif kind == "landed_state":
                st.landed_state = value
            elif kind == "armed":
                st.armed = value
            elif kind == "progress":
                st.progress = value
                self._progress(*value)
            st.flown_landed |= st.landed_state in AIRBORNE_STATES
            st.flown_armed |= bool(st.armed)

    def _progress(self, current: int, total: int) -> None:
        if not self.mission or (total > 0 and total != self.mission_total):
            return  # no mission of ours, or a report about the previous one
        while self.reported < len(self.mission) and self.mission[self.reported][0] < current:
            self.reached.append(self.mission[self.reported][1])
            self.reported += 1

    # -- reading -------------------------------------------------------------------------------
    def report(self, now: float) -> tuple[VehicleState, list[int], str | None] | None:
        """The latest state, the nodes reached since the last report and the commanded
        mode still to be shown by the vehicle (if any); ``None`` if not fresh."""
        with self.lock:
            st = self.state
            if now - st.last > self.fleet.stale_after:
                return None
            reached, self.reached = self.reached, []
            if self.intent is not None and now > self.intent_until:
                self.intent = None
            return dataclasses.replace(st), reached, self.intent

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
        if vehicle is not None:
            vehicle.cancel_upload()
        self.thread.join(self.fleet.timeout + 2.0)
        with self.lock:
            vehicle, self.vehicle = self.vehicle, None
        if vehicle is not None:
            vehicle.close()


def _default_connect(url: str, timeout: float) -> Any:
    from swarmsearch.vehicles.mavsdk_link import MavsdkVehicle

    return MavsdkVehicle(url, timeout)


class MavlinkFleet:
    """Real vehicles over MAVLink (MAVSDK), one connection URL per UAV.

    Parameters
    ----------
    instance
        The mission's instance; it must have a geographic frame (``geojson`` missions).
    options
        ``connections``: one MAVSDK connection URL per UAV of the instance, in UAV order
        (a list, or an object keyed by UAV index), e.g. ``["udpin://0.0.0.0:14541",
        "udpin://0.0.0.0:14542"]``. Optional: ``timeout`` (s, default 10: heartbeat wait
        and every transfer/command), ``stale_after`` (s, default 3: a vehicle silent
        that long is not reported, so the engine declares it lost after its
        ``lost_after``), ``arm`` (default true: arm a vehicle on the ground before
        starting its mission) and ``home_radius`` (m, default 15: a vehicle that lands
        this close to the source is home, further away it is ``depleted``).
    wait
        Wait for every vehicle to answer (up to ``timeout``) and raise a
        :class:`SwarmSearchError` naming those that did not; without it (a restart)
        vehicles connect in the background and commands wait for them.
    connect
        ``connect(url, timeout)`` returning a connected vehicle (for tests of other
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
                f"UAV {link.uav} ({link.url}): {link.error or 'no answer'}" for link in missing
            )
            raise SwarmSearchError(f"mavlink: {why}")

    # -- commands ------------------------------------------------------------------------------
    def _link(self, uav: int) -> _Link:
        if not 0 <= uav < len(self.links):
            raise SwarmSearchError(f"unknown UAV {uav} (UAVs 0..{len(self.links) - 1})")
        return self.links[uav]

    def upload(self, uav: int, route: Sequence[int]) -> None:
        """Upload ``route`` as the vehicle's mission and start it (in the background)."""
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

    # -- telemetry -----------------------------------------------------------------------------
    def advance(self, dt: float) -> list[Telemetry]:
        """The latest telemetry of every vehicle heard from in the last ``stale_after`` s.

        ``dt`` is ignored: real vehicles fly in real time. A vehicle that has not sent a
        position yet (but heartbeats) is reported at its start node, where the engine
        believes it is.
        """
        now = time.monotonic()
        sx, sy = (float(c) for c in self.instance.coords[self.instance.source])
        out = []
        for link in self.links:
            got = link.report(now)
            if got is None:
                continue
            st, reached, intent = got
            if st.lat is None or st.lon is None:  # no position yet: where the engine thinks
                x, y = self.instance.coords[self.instance.starts[link.uav]]
            else:
                x, y = self.frame.from_lonlat(np.array([[st.lon, st.lat]]))[0]
            near = math.hypot(float(x) - sx, float(y) - sy) <= self.home_radius
            battery = 1.0 if st.battery is None else st.battery
            mode = fleet_mode(st, near)
            if intent is not None and mode not in ("landed", "depleted"):
                if mode == intent:
                    link.shown(mode)
                mode = intent
            out.append(
                Telemetry(
                    link.uav, float(x), float(y), battery, self.capacities[link.uav], mode, reached
                )
            )
        return out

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
        }

    @classmethod
    def restore(cls, instance: Instance, state: Mapping[str, Any]) -> MavlinkFleet:
        """Reconnect after a restart (in the background: vehicles may be out of range)."""
        return cls(instance, state, wait=False)

    def close(self) -> None:
        """Stop the workers and release every connection (idempotent)."""
        for link in self.links:
            link.close()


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
