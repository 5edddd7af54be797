"""Building the C2's fleets by kind; the protocol itself lives in :mod:`swarmsearch.vehicles`.

The engine talks to every fleet through :class:`swarmsearch.vehicles.protocol.Fleet`
(re-exported here with :class:`~swarmsearch.vehicles.protocol.Telemetry` and
:data:`~swarmsearch.vehicles.protocol.MODES`). A simulator
(:class:`swarmsearch.c2.sim.SimFleet`) is the default backend; real vehicles fly behind
the same protocol over MAVLink (:class:`swarmsearch.c2.mavlink_fleet.MavlinkFleet`,
fleet kind ``mavlink``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from swarmsearch.errors import UnsupportedError
from swarmsearch.instance import Instance
from swarmsearch.vehicles.protocol import MODES, Fleet, Notice, Telemetry

if TYPE_CHECKING:
    from swarmsearch.c2.mavlink_fleet import MavlinkFleet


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


__all__ = [
    "MODES",
    "Fleet",
    "MavlinkFleet",
    "Notice",
    "Telemetry",
    "make_fleet",
    "restore_fleet",
]
