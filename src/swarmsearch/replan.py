"""Replanning is planning: the residual instance of a mission in flight.

While the fleet flies, the C2 server knows which nodes have been visited, where each
UAV is and how much flight time it has left. :func:`residual_instance` turns that
into an ordinary :class:`~swarmsearch.instance.Instance` - the unvisited nodes, each
flying UAV's position as its start node, its remaining flight time as its budget,
every tour ending at the source - so that any registered planner can replan it
through the front door. :meth:`Residual.to_original` maps the new tours back.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence

import numpy as np

from swarmsearch.errors import InvalidInstanceError
from swarmsearch.instance import Instance
from swarmsearch.plan import Plan


@dataclasses.dataclass(frozen=True)
class Residual:
    """A residual instance and the maps back to the mission's instance.

    Attributes
    ----------
    instance
        The problem left to plan: node 0 is the source, then the unvisited nodes,
        then one start node per planned UAV (its current position, score 0).
    nodes
        ``nodes[r]`` is the original index of residual node ``r``, or -1 for a
        UAV position node.
    uavs
        ``uavs[q]`` is the original index of residual UAV ``q``.
    stranded
        Original indices of flying UAVs that cannot reach the source with their
        remaining flight time: they must fly home directly and are not planned.
    """

    instance: Instance
    nodes: tuple[int, ...]
    uavs: tuple[int, ...]
    stranded: tuple[int, ...]

    def to_original(self, plan: Plan) -> dict[int, list[int]]:
        """Each planned UAV's new route in original node indices, from its next node on.

        The position node is dropped: the route is what the UAV flies from where it is,
        ending at the source.
        """
        out = {}
        for q, tour in enumerate(plan.tours):
            route = [self.nodes[r] for r in tour if self.nodes[r] >= 0]
            out[self.uavs[q]] = route
        return out


def residual_instance(
    instance: Instance,
    visited: Iterable[int],
    positions: Sequence[tuple[float, float] | None],
    remaining: Sequence[float],
    airborne: Sequence[bool] | None = None,
    wind: tuple[float, float] | None = None,
) -> Residual:
    """The instance left to plan for a fleet in flight.

    Parameters
    ----------
    instance
        The mission's instance (coordinates in metres).
    visited
        Original node indices already visited (they stay visited).
    positions
        Per original UAV its position ``(x, y)`` in the instance's metres, or
        ``None`` for a UAV that is not to be planned (lost, landed, home).
    remaining
        Per original UAV its remaining flight time in seconds (a reserve, if any, is
        applied by the front door's ``reserve``).
    airborne
        Per original UAV whether it is in the air (no take-off left to fly); default:
        every UAV away from the source is airborne, one at the source is not.
    wind
        The wind to plan with (e.g. estimated from telemetry); default the instance's.

    Returns
    -------
    Residual
    """
    if len(positions) != instance.n_uavs or len(remaining) != instance.n_uavs:
        raise InvalidInstanceError(
            f"residual: need a position and a remaining time for each of {instance.n_uavs} UAVs"
        )
    done = np.zeros(instance.n, dtype=bool)
    seen = [int(v) for v in visited]
    if any(not 0 <= v < instance.n for v in seen):
        raise InvalidInstanceError("residual: a visited node is not in the instance")
    done[seen] = True
    done[instance.source] = True
    open_nodes = np.flatnonzero(~done)
    if airborne is not None and len(airborne) != instance.n_uavs:
        raise InvalidInstanceError(
            f"residual: need an airborne flag for each of {instance.n_uavs} UAVs"
        )
    model = instance if wind is None else instance.replace(wind=wind)
    s_xy = instance.coords[instance.source]
    planned, stranded, starts_xy, budgets, takeoff = [], [], [], [], []
    for k, (pos, left) in enumerate(zip(positions, remaining)):
        if pos is None:
            continue
        xy = np.asarray(pos, dtype=np.float64)
        flying = bool(np.any(xy != s_xy)) if airborne is None else bool(airborne[k])
        up = 0.0 if flying else instance.takeoff_time[k]
        home = model.time_between(xy, s_xy, k) + up + instance.landing_time[k]
        if not left >= home:
            stranded.append(k)
            continue
        planned.append(k)
        starts_xy.append(xy)
        budgets.append(float(left))
        takeoff.append(up)
    node_ids = [instance.source, *open_nodes.tolist()] + [-1] * len(planned)
    coords = np.vstack([instance.coords[[instance.source, *open_nodes.tolist()]], *starts_xy])
    scores = np.concatenate([[0.0], instance.scores[open_nodes], np.zeros(len(planned))])
    first_start = 1 + len(open_nodes)
    if not planned:
        # Nothing flies: an empty fleet is not an instance; say so to the caller.
        raise InvalidInstanceError("residual: no UAV left to plan")
    residual = Instance(
        coords=coords,
        source=0,
        speed=instance.speed,
        budgets=budgets,
        scores=scores,
        starts=list(range(first_start, first_start + len(planned))),
        name=f"{instance.name} (residual)".strip(),
        frame=instance.frame,
        speeds=[instance.speeds[k] for k in planned],
        wind=model.wind,
        takeoff_time=takeoff,
        landing_time=[instance.landing_time[k] for k in planned],
        waypoint_time=instance.waypoint_time,
        airspace=instance.airspace,
    )
    return Residual(residual, tuple(node_ids), tuple(planned), tuple(stranded))
