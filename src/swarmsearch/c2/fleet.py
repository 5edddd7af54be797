"""The one small interface between the mission engine and the vehicles that fly.

The engine never moves a vehicle itself: it uploads routes (node indices of the
mission's instance), commands hold / return-to-launch, and reads back telemetry.
A simulator (:class:`swarmsearch.c2.sim.SimFleet`) is the default backend; real
vehicles fly behind the same interface over MAVLink
(:class:`swarmsearch.c2.mavlink_fleet.MavlinkFleet`, fleet kind ``mavlink``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol

from swarmsearch.errors import UnsupportedError
from swarmsearch.instance import Instance

if TYPE_CHECKING:
    from swarmsearch.c2.mavlink_fleet import MavlinkFleet

#: Vehicle modes a backend reports.
MODES = ("idle", "mission", "hold", "rtl", "landed", "depleted")


@dataclasses.dataclass
class Telemetry:
    """One report from one vehicle.

    Attributes
    ----------
    uav
        Vehicle index in the mission (the UAV index of the mission's instance).
    x, y
        Position in the instance's metres.
    battery
        Remaining battery as a fraction of a full one (0..1).
    capacity
        Full battery in seconds of flight per the model (the UAV's budget).
    mode
        One of :data:`MODES`.
    reached
        Nodes of the uploaded route reached since the last report, in order.
    velocity
        Ground velocity ``(vx, vy)`` in m/s in the instance's frame, if reported.
    airspeed, heading
        Airspeed in m/s and heading in degrees true (where the nose points, i.e. the
        direction of the air velocity), if reported; with ``velocity`` they give the
        wind directly (:mod:`swarmsearch.c2.wind`).
    """

    uav: int
    x: float
    y: float
    battery: float
    capacity: float
    mode: str
    reached: list[int] = dataclasses.field(default_factory=list)
    velocity: tuple[float, float] | None = None
    airspeed: float | None = None
    heading: float | None = None


class Fleet(Protocol):
    """What the mission engine needs from a fleet backend."""

    kind: str

    def upload(self, uav: int, route: Sequence[int]) -> None:
        """Fly ``route`` (instance node indices, ending at the source) from where it is."""

    def hold(self, uav: int) -> None:
        """Stop and hover where it is."""

    def rtl(self, uav: int) -> None:
        """Fly straight back to the source and land."""

    def advance(self, dt: float) -> list[Telemetry]:
        """Let ``dt`` seconds pass; return a report from every vehicle that answers."""

    def inject(self, fault: Mapping[str, Any]) -> dict[str, Any]:
        """Inject a fault (simulators only)."""

    def snapshot(self) -> dict[str, Any]:
        """A JSON-ready state from which :func:`restore_fleet` rebuilds the fleet."""


def make_fleet(kind: str, instance: Instance, options: Mapping[str, Any] | None = None) -> Fleet:
    """Build a fleet backend by kind (``sim`` or ``mavlink``)."""
    if kind == "sim":
        from swarmsearch.c2.sim import SimFleet

        return SimFleet.from_options(instance, options or {})
    if kind == "mavlink":
        from swarmsearch.c2.mavlink_fleet import MavlinkFleet

        return MavlinkFleet(instance, options or {})
    raise UnsupportedError(f"unknown fleet kind {kind!r} (choose from: sim, mavlink)")


def restore_fleet(kind: str, instance: Instance, state: Mapping[str, Any]) -> Fleet:
    """Rebuild a fleet from :meth:`Fleet.snapshot` after a restart."""
    if kind == "sim":
        from swarmsearch.c2.sim import SimFleet

        return SimFleet.restore(instance, state)
    if kind == "mavlink":
        from swarmsearch.c2.mavlink_fleet import MavlinkFleet

        return MavlinkFleet.restore(instance, state)
    raise UnsupportedError(f"cannot restore a fleet of kind {kind!r}")


def __getattr__(name: str) -> Any:
    """``fleet.MavlinkFleet`` without importing the MAVLink backend up front (no cycle)."""
    if name == "MavlinkFleet":
        from swarmsearch.c2.mavlink_fleet import MavlinkFleet

        return MavlinkFleet
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["MODES", "Fleet", "MavlinkFleet", "Telemetry", "make_fleet", "restore_fleet"]
