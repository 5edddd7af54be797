"""The vehicle protocol: what every fleet (simulated or real) offers the mission engine.

The C2 engine (:mod:`swarmsearch.c2.mission`) never moves a vehicle itself: it uploads
routes (node indices of the mission's instance), commands hold / return-to-launch and
reads back :class:`Telemetry`. Every fleet implements :class:`Fleet`: the simulator
(:class:`swarmsearch.c2.sim.SimFleet`) and real vehicles over MAVLink
(:class:`swarmsearch.c2.mavlink_fleet.MavlinkFleet`), which drives one
:class:`Autopilot` per UAV (:class:`swarmsearch.vehicles.mavsdk_link.MavsdkVehicle`).

Nothing here imports a solver, a fleet or MAVSDK: it is the contract, checked by mypy
wherever a fleet or an autopilot is handed over.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from swarmsearch.vehicles.mission import MissionItem

#: Vehicle modes a fleet reports.
MODES = ("idle", "mission", "hold", "rtl", "landed", "depleted")
#: Notice kinds the operator must act on (the page shows them as alerts).
ALERTS = ("refused", "no_telemetry")


@dataclasses.dataclass
class Notice:
    """Something a vehicle or its link said that the operator should read.

    Attributes
    ----------
    kind
        ``autopilot`` (the autopilot's own text, ``STATUSTEXT``), ``refused`` (a command
        the vehicle refused, or that could not be sent: pre-flight checks not passed, no
        fresh telemetry, a failed upload), ``no_telemetry`` (heartbeats but no position
        or battery after asking for them). :data:`ALERTS` are the ones to act on.
    message
        One line, UAVs counted from 1, the autopilot's own words quoted.
    """

    kind: str
    message: str


@dataclasses.dataclass
class Telemetry:
    """One report from one vehicle; ``None`` means unknown, never a default.

    Attributes
    ----------
    uav
        Vehicle index in the mission (the UAV index of the mission's instance).
    x, y
        Position in the instance's metres (``None``: no fresh position).
    battery
        Remaining battery as a fraction of a full one, 0..1 (``None``: no fresh reading).
    capacity
        Full battery in seconds of flight per the model (the UAV's budget).
    mode
        One of :data:`MODES`, or ``None`` while the vehicle's flight state is not known
        (a link just connected has heard neither its flight mode nor whether it is in
        the air): the engine keeps the status it had. Never ``idle`` for unknown: an
        engine would take a flying vehicle for one on the ground and end its mission.
    reached
        Nodes reached since the last report, in order, each from evidence (the vehicle
        said so live, or its position came within tolerance of the node).
    notices
        What the vehicle or its link said since the last report.
    velocity
        Ground velocity ``(vx, vy)`` in m/s in the instance's frame, if reported.
    airspeed, heading
        Airspeed in m/s and heading in degrees clockwise from the instance frame's
        ``y`` axis (north; a vehicle's true heading is turned into the frame as its
        positions are), where the nose points, i.e. the direction of the air velocity,
        if reported (so not by a multirotor, whose nose need not follow it); with
        ``velocity`` they give the wind directly (:mod:`swarmsearch.c2.wind`).
    wind
        The autopilot's own wind estimate ``(wx, wy)``, m/s the air moves towards in
        the instance's frame, if reported (preferred by the estimator).
    """

    uav: int
    x: float | None
    y: float | None
    battery: float | None
    capacity: float
    mode: str | None
    reached: list[int] = dataclasses.field(default_factory=list)
    notices: list[Notice] = dataclasses.field(default_factory=list)
    velocity: tuple[float, float] | None = None
    airspeed: float | None = None
    heading: float | None = None
    wind: tuple[float, float] | None = None

    @property
    def stale(self) -> bool:
        """Whether position or battery is unknown (the UAV must not be planned from a guess)."""
        return self.x is None or self.y is None or self.battery is None


class Fleet(Protocol):
    """What the mission engine needs from a fleet: the one vehicle protocol."""

    kind: str

    def upload(self, uav: int, route: Sequence[int]) -> None:
        """Fly ``route`` (instance node indices, ending at the source) from where it is."""
        ...

    def hold(self, uav: int) -> None:
        """Stop and hover where it is."""
        ...

    def rtl(self, uav: int) -> None:
        """Fly straight back to the source and land."""
        ...

    def advance(self, dt: float) -> list[Telemetry]:
        """Let ``dt`` seconds pass; return a report from every vehicle that answers."""
        ...

    def now(self) -> float | None:
        """Wall-clock seconds for a fleet flying in real time (the mission clock follows
        it), ``None`` for a simulator (the mission clock is what the engine steps)."""
        ...

    def inject(self, fault: Mapping[str, Any]) -> dict[str, Any]:
        """Inject a fault (simulators only)."""
        ...

    def snapshot(self) -> dict[str, Any]:
        """A JSON-ready state from which the fleet is rebuilt after a restart."""
        ...

    def close(self) -> None:
        """Release what the fleet holds (links, threads); idempotent."""
        ...


class Vehicle(Protocol):
    """A connected vehicle that accepts missions (what ``swarmsearch upload`` needs)."""

    @property
    def system_id(self) -> int:
        """The vehicle's MAVLink system id."""
        ...

    def upload_mission(self, items: Sequence[MissionItem]) -> None:
        """Replace the vehicle's mission with ``items`` (raises ``SwarmSearchError``)."""
        ...

    def close(self) -> None:
        """Release the connection."""
        ...


class Autopilot(Vehicle, Protocol):
    """A connected autopilot a fleet flies: telemetry in, commands out.

    Every command blocks until the vehicle answers (bounded by the link's timeout)
    and raises ``SwarmSearchError`` naming the vehicle if it refuses or stays silent.
    """

    @property
    def is_ardupilot(self) -> bool:
        """Whether it runs ArduPilot (mission item 0 is home; streams must be asked for)."""
        ...

    def watch(self, callback: Callable[[str, Any], None]) -> None:
        """Deliver telemetry as ``callback(kind, value)`` (see the implementation)."""
        ...

    def request_telemetry(self, rate_hz: float) -> None:
        """Ask the vehicle to stream what :meth:`watch` reports at ``rate_hz``."""
        ...

    def arm(self) -> None:
        """Arm the motors."""
        ...

    def disarm(self) -> None:
        """Disarm (on the ground)."""
        ...

    def set_current_item(self, seq: int) -> None:
        """Make mission item ``seq`` the one flown next (``MISSION_SET_CURRENT``)."""
        ...

    def start_mission(self) -> None:
        """Fly the uploaded mission (mission / AUTO mode)."""
        ...

    def hold(self) -> None:
        """Stop and hover where it is."""
        ...

    def return_to_launch(self) -> None:
        """Return to the launch point and land."""
        ...

    def cancel_upload(self) -> None:
        """Cancel a mission upload in progress (none: nothing happens)."""
        ...


#: ``connect(url, timeout)``: an autopilot answering on a connection URL.
Connect = Callable[[str, float], Autopilot]

__all__ = ["ALERTS", "MODES", "Autopilot", "Connect", "Fleet", "Notice", "Telemetry", "Vehicle"]
