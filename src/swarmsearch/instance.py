"""The search problem: waypoints, a source, the fleet's flight model and budgets.

An :class:`Instance` is immutable and knows nothing of planners. Every flight time in
swarmsearch comes from its flight model (:mod:`swarmsearch.flight`): per-UAV cruise
airspeed, a steady wind, take-off and landing time per sortie and an overhead per
visited waypoint. Planners, plan checks, metrics, exports, the simulator and the C2
all ask the instance (:meth:`Instance.cost_matrix`, :meth:`Instance.leg_times`,
:meth:`Instance.tour_time`, :meth:`Instance.time_between`), so they agree to the last
bit. Without the optional fields a leg takes euclidean distance / ``speed``, exactly
as before they existed.

Time of a tour ``[t_0, ..., t_m]`` of UAV ``k`` (:meth:`Instance.tour_time`)::

    takeoff_time[k] + sum of leg times + waypoint_time * (arrivals) + landing_time[k]

where the legs are flown at ``speeds[k]`` in ``wind``, an *arrival* is an entry
``t_p`` (``p >= 1``) that is not the source and differs from ``t_{p-1}``, and a tour
that never leaves the source (``[s, s]``) takes 0. Take-off is charged to every tour
that flies: a residual instance of a fleet in flight sets it to 0 for airborne UAVs.

Planners see the same model as arc costs (:meth:`Instance.cost_matrix`):
``c_k(i, j) = leg_k(i, j) + waypoint_time * [j != s]`` for ``i != j``, and budgets
less take-off and landing (applied by the front door), so a planner's sum of arc
costs is exactly the tour time the plan check computes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Callable, Mapping, Sequence
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from swarmsearch import flight
from swarmsearch.airspace import Airspace, Router
from swarmsearch.errors import InvalidInstanceError, SwarmSearchError, TooLargeError
from swarmsearch.limits import MAX_SECONDS, MAX_SPEED

#: Largest instance for which :meth:`Instance.cost_matrix` builds a dense n x n matrix
#: (8 bytes per entry: 10,000 nodes is 800 MB).
DENSE_LIMIT = 10_000
#: The dense matrices are computed in blocks of rows of about this many entries (the
#: deadline of :meth:`Instance.cost_matrix` is checked between blocks; ~10-50 ms each).
MATRIX_BLOCK = 1_000_000
#: From this many nodes up, the matrix of an instance with no wind, airspace or terrain is
#: computed by a numba kernel (:mod:`swarmsearch._matrix_kernel`: the same values, several
#: times faster; below, numpy's blocks take milliseconds and need no compiled code).
FAST_MATRIX_NODES = 1000

#: Relative tolerance on budgets when checking a plan: planners add arc times in
#: a different order than the checker, which changes the last bits of a sum.
BUDGET_RTOL = 1e-9

_FIELDS = (
    "nodes",
    "source",
    "speed",
    "budgets",
    "name",
    "scores",
    "starts",
    "speeds",
    "wind",
    "takeoff_time",
    "landing_time",
    "waypoint_time",
    "climb_rate",
    "descent_rate",
    "frame",
    "meta",
    "airspace",
)


@dataclasses.dataclass(frozen=True, eq=False, init=False)
class Instance:
    """A multi-UAV search problem on a complete graph of waypoints.

    Parameters
    ----------
    coords
        Planar node coordinates in metres, shape ``(n, 2)``.
    source
        Index of the source node ``s``, where every tour ends (and, by default,
        starts).
    speed
        Cruise airspeed ``v`` in m/s of every UAV without its own entry in ``speeds``.
    budgets
        Flight-time budget ``B(k)`` of each UAV in seconds.
    scores
        Score of each node (default 1: the objective is plain coverage).
    starts
        Start node of each UAV (default the source). A UAV already in flight
        starts where it is and still ends at the source.
    speeds
        Cruise airspeed of each UAV in m/s (default ``speed`` for all).
    wind
        Steady wind ``(wx, wy)`` in m/s, the vector the air moves towards, in the
        instance's metres frame (default calm). Must be slower than every UAV.
    takeoff_time, landing_time
        Seconds per sortie for take-off and climb, and descent and landing: one number
        for every UAV or one per UAV (default 0).
    waypoint_time
        Seconds of overhead per waypoint arrival (stop-and-go, photo, turn; default 0).
    climb_rate, descent_rate
        Largest vertical speeds in m/s over terrain (a geographic ``frame`` with a
        ground model, ``swarmsearch area --dem``): a leg between waypoints at different
        heights above the launch takes at least its height change at these rates
        (:class:`swarmsearch.flight.Vertical`). Default without them, or with a frame
        with a terrain: :data:`~swarmsearch.flight.DEFAULT_CLIMB_RATE` and
        :data:`~swarmsearch.flight.DEFAULT_DESCENT_RATE`; without a terrain every
        waypoint is at one height and they change nothing.
    name
        Free-form label.
    frame
        Optional geographic frame (how local metres map to latitude/longitude).
    meta
        Optional free-form, JSON-serialisable metadata (e.g. generator settings).
    airspace
        Optional no-fly zones and flight region (:class:`~swarmsearch.airspace.Airspace`
        or its JSON form): a leg whose straight segment is blocked is flown, and timed,
        along its shortest route around them (:meth:`leg_route`). Every node but the
        UAVs' own start positions must lie outside the zones and inside the region.

    Examples
    --------
    >>> inst = Instance([[0, 0], [30, 40]], source=0, speed=10.0, budgets=[60.0])
    >>> inst.travel_time(0, 1)
    5.0
    >>> windy = inst.replace(wind=(5.0, 0.0), takeoff_time=20.0, landing_time=15.0)
    >>> round(windy.travel_time(0, 1), 3), round(windy.travel_time(1, 0), 3)
    (4.11, 8.11)
    >>> round(windy.tour_time(0, [0, 1, 0]), 3)
    47.22
    """

    coords: np.ndarray
    source: int
    speed: float
    budgets: tuple[float, ...]
    scores: np.ndarray
    starts: tuple[int, ...]
    name: str
    frame: Mapping[str, Any] | None
    meta: Mapping[str, Any] | None
    speeds: tuple[float, ...]
    wind: tuple[float, float]
    takeoff_time: tuple[float, ...]
    landing_time: tuple[float, ...]
    waypoint_time: float
    climb_rate: float | None
    descent_rate: float | None
    airspace: Airspace | None

    def __init__(
        self,
        coords: Any,
        source: int,
        speed: float,
        budgets: Sequence[float] | np.ndarray,
        scores: Sequence[float] | np.ndarray | None = None,
        starts: Sequence[int] | None = None,
        name: str = "",
        frame: Mapping[str, Any] | None = None,
        meta: Mapping[str, Any] | None = None,
        speeds: Sequence[float] | np.ndarray | None = None,
        wind: Sequence[float] | np.ndarray | None = None,
        takeoff_time: float | Sequence[float] | np.ndarray = 0.0,
        landing_time: float | Sequence[float] | np.ndarray = 0.0,
        waypoint_time: float = 0.0,
        airspace: Airspace | Mapping[str, Any] | None = None,
        climb_rate: float | None = None,
        descent_rate: float | None = None,
    ) -> None:
        # All validation lives here, so every way of building an instance is checked.
        xy = _coords(coords)
        n = len(xy)
        s = _index(source, n, "source")
        fleet = _budgets(budgets)
        if starts is None:
            begin = (s,) * len(fleet)
        else:
            if isinstance(starts, (str, bytes)) or not isinstance(starts, Sequence):
                raise InvalidInstanceError("starts: must be a list of node indices, one per UAV")
            if len(starts) != len(fleet):
                raise InvalidInstanceError(
                    f"starts: has {len(starts)} entries but there are {len(fleet)} budgets"
                )
            begin = tuple(_index(v, n, f"starts[{k}]") for k, v in enumerate(starts))
        if not isinstance(name, str):
            raise InvalidInstanceError("name: must be a string")
        for label, value in (("frame", frame), ("meta", meta)):
            if value is not None and not isinstance(value, Mapping):
                raise InvalidInstanceError(f"{label}: must be an object")
        cruise = _bounded(_positive(speed, "speed"), MAX_SPEED, "speed", "m/s")
        airspeeds = _per_uav(speeds, len(fleet), "speeds", cruise, positive=True)
        air = _wind(wind, airspeeds)
        values: tuple[tuple[str, Any], ...] = (
            ("coords", xy),
            ("source", s),
            ("speed", cruise),
            ("budgets", fleet),
            ("scores", _scores(scores, n)),
            ("starts", begin),
            ("name", name),
            ("frame", None if frame is None else freeze(frame, "frame")),
            ("meta", None if meta is None else freeze(meta, "meta")),
            ("speeds", airspeeds),
            ("wind", air),
            ("takeoff_time", _per_uav(takeoff_time, len(fleet), "takeoff_time", 0.0)),
            ("landing_time", _per_uav(landing_time, len(fleet), "landing_time", 0.0)),
            ("waypoint_time", _seconds(waypoint_time, "waypoint_time")),
            ("climb_rate", _rate(climb_rate, "climb_rate")),
            ("descent_rate", _rate(descent_rate, "descent_rate")),
            ("airspace", _airspace(airspace, xy, s, begin)),
        )
        for field, value in values:
            object.__setattr__(self, field, value)
        _ = self.vertical  # validates the frame's terrain when there is one

    # -- sizes ---------------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of nodes, the source included."""
        return len(self.coords)

    @property
    def n_uavs(self) -> int:
        """Number of UAVs ``K``."""
        return len(self.budgets)

    @property
    def total_score(self) -> float:
        """Score of visiting every node."""
        return float(self.scores.sum())

    # -- the flight model ----------------------------------------------------------------
    @property
    def calm(self) -> bool:
        """Whether there is no wind (every leg takes as long both ways)."""
        return self.wind == (0.0, 0.0)

    @property
    def uniform(self) -> bool:
        """Whether every UAV has the same airspeed, take-off and landing time."""
        return (
            len(set(self.speeds)) == 1
            and len(set(self.takeoff_time)) == 1
            and len(set(self.landing_time)) == 1
        )

    @cached_property
    def vertical(self) -> flight.Vertical | None:
        """The heights over terrain and their rates, if the frame has a ground model."""
        terrain = None if self.frame is None else self.frame.get("terrain")
        if terrain is None:
            return None
        from swarmsearch.terrain import Terrain

        altitude = _finite(self.frame.get("altitude"), "frame.altitude")  # type: ignore[union-attr]
        return flight.Vertical(
            Terrain.from_dict(terrain),
            altitude,
            flight.DEFAULT_CLIMB_RATE if self.climb_rate is None else self.climb_rate,
            flight.DEFAULT_DESCENT_RATE if self.descent_rate is None else self.descent_rate,
        )

    @property
    def symmetric(self) -> bool:
        """Whether every leg takes as long both ways: calm air, and over terrain equal
        climb and descent rates."""
        return self.calm and (self.vertical is None or self.vertical.symmetric)

    @property
    def has_flight_model(self) -> bool:
        """Whether any optional flight-model field differs from still air and no overheads."""
        return not (
            self.calm
            and all(v == self.speed for v in self.speeds)
            and not any(self.takeoff_time)
            and not any(self.landing_time)
            and self.waypoint_time == 0.0
            and self.vertical is None
        )

    def _uav(self, k: int | None) -> int:
        if k is None:
            if len(set(self.speeds)) > 1:
                raise ValueError("the UAVs fly at different speeds: say which UAV (k=...)")
            return 0
        if not 0 <= k < self.n_uavs:
            raise IndexError(f"UAV index {k} out of range (0..{self.n_uavs - 1})")
        return int(k)

    def leg_times(self, a: np.ndarray, b: np.ndarray, k: int | None = None) -> np.ndarray:
        """Seconds UAV ``k`` takes to fly legs ``a[i] -> b[i]`` (points in metres).

        ``k`` may be omitted when every UAV flies at the same speed. With an
        airspace, a blocked leg is timed along its route (:meth:`leg_route`): the sum
        of its sub-legs' times (inf when no route exists). Over terrain each straight
        segment takes at least its height change at the climb or descent rate.
        """
        speed = self.speeds[self._uav(k)]
        if self.airspace is None:
            return flight.segment_times(a, b, speed, self.wind, self.vertical)
        return self._router.leg_times(a, b, speed, self.wind, self.vertical)

    def leg_route(
        self, a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray
    ) -> np.ndarray:
        """Via-points ``(m, 2)`` (metres) of the leg from point ``a`` to point ``b``.

        Empty when the straight leg is free (always without an airspace). The route is
        the same for every UAV and wind (the shortest in length).

        Raises
        ------
        InvalidInstanceError
            When no route avoids the zones.
        """
        if self.airspace is None:
            return np.empty((0, 2))
        return self._router.route(a, b)

    @property
    def _router(self) -> Router:
        # Built once per airspace and shared by every instance made from it (replace,
        # residual instances): the visibility graph does not depend on the nodes.
        assert self.airspace is not None
        return self.airspace.router

    def time_between(
        self, a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray, k: int | None = None
    ) -> float:
        """Seconds UAV ``k`` takes from any point ``a`` to any point ``b`` (metres).

        This is the one way to time a flight from a position that is not a node, e.g.
        a UAV in flight to its next waypoint or home.
        """
        pa = np.asarray(a, dtype=np.float64).reshape(1, 2)
        pb = np.asarray(b, dtype=np.float64).reshape(1, 2)
        return float(self.leg_times(pa, pb, k)[0])

    def travel_times(
        self, i: int, js: np.ndarray | Sequence[int] | None = None, k: int | None = None
    ) -> np.ndarray:
        """Leg times in seconds from node ``i`` to nodes ``js`` (default all) for UAV ``k``."""
        other = self.coords if js is None else self.coords[np.asarray(js, dtype=np.intp)]
        return self.leg_times(self.coords[i], other, k)

    def travel_time(self, i: int, j: int, k: int | None = None) -> float:
        """Leg time in seconds of the arc ``(i, j)`` for UAV ``k``."""
        return self.time_between(self.coords[i], self.coords[j], k)

    def path_time(self, nodes: Sequence[int] | np.ndarray, k: int | None = None) -> float:
        """Sum of the leg times along ``nodes`` in order (no overheads; 0 for < 2 nodes)."""
        idx = np.asarray(nodes, dtype=np.intp)
        if len(idx) < 2:
            return 0.0
        return float(np.sum(self.leg_times(self.coords[idx[:-1]], self.coords[idx[1:]], k)))

    def arrivals(self, tour: Sequence[int] | np.ndarray) -> int:
        """Waypoint arrivals of a tour: entries after the first that are not the source
        and differ from the entry before them (each costs ``waypoint_time``)."""
        idx = np.asarray(tour, dtype=np.intp)
        if len(idx) < 2:
            return 0
        later = idx[1:]
        return int(np.count_nonzero((later != self.source) & (later != idx[:-1])))

    def flies(self, tour: Sequence[int] | np.ndarray) -> bool:
        """Whether a tour leaves the ground: it starts away from the source or moves."""
        idx = np.asarray(tour, dtype=np.intp)
        return bool(len(idx) and (idx[0] != self.source or np.any(idx != self.source)))

    def tour_time(self, k: int, tour: Sequence[int] | np.ndarray) -> float:
        """Seconds UAV ``k`` needs for ``tour``: take-off, legs, waypoint overheads, landing."""
        k = self._uav(k)
        if not self.flies(tour):
            return 0.0
        legs = self.path_time(tour, k)
        overhead = self.waypoint_time * self.arrivals(tour)
        return float(self.takeoff_time[k] + legs + overhead + self.landing_time[k])

    def tour_breakdown(self, k: int, tour: Sequence[int] | np.ndarray) -> dict[str, float]:
        """The parts of :meth:`tour_time`, and the time the wind costs on the legs."""
        k = self._uav(k)
        if not self.flies(tour):
            return dict.fromkeys(("takeoff", "legs", "waypoints", "landing", "wind"), 0.0)
        legs = self.path_time(tour, k)
        still = self.replace(wind=None).path_time(tour, k) if not self.calm else legs
        return {
            "takeoff": self.takeoff_time[k],
            "legs": legs,
            "waypoints": self.waypoint_time * self.arrivals(tour),
            "landing": self.landing_time[k],
            "wind": legs - still,
        }

    def uav_classes(self) -> tuple[int, ...]:
        """For each UAV, the index of the first UAV with the same airspeed.

        UAVs of one class share one cost matrix.
        """
        first: dict[float, int] = {}
        return tuple(first.setdefault(v, k) for k, v in enumerate(self.speeds))

    def cost_matrix(
        self, k: int | None = None, *, give_up: Callable[[], bool] | None = None
    ) -> np.ndarray:
        """UAV ``k``'s dense matrix of planner arc costs, computed once (read-only).

        ``c[i, j]`` is the leg time of ``(i, j)`` plus ``waypoint_time`` when ``j`` is
        not the source, and ``c[i, i] = 0``; it is asymmetric in wind. ``k`` may be
        omitted when every UAV flies at the same speed. It is computed in blocks of rows
        (:data:`MATRIX_BLOCK` entries); ``give_up`` is asked before each block whether
        to stop (a deadline on the caller's own clock, say).

        Raises
        ------
        TooLargeError
            If the instance has more than :data:`DENSE_LIMIT` nodes.
        TimeoutError
            If ``give_up`` said so before the matrix was complete (nothing is kept: a
            later call starts again).
        """
        cls = self.uav_classes()[self._uav(k)]
        matrix = self._cost_matrices.get(cls)
        if matrix is None:
            matrix = self._build_cost_matrix(cls, give_up)
            self._cost_matrices[cls] = matrix
        return matrix

    @property
    def still_air_matrix(self) -> bool:
        """Whether :meth:`cost_matrix` uses the still-air kernel (from
        :data:`FAST_MATRIX_NODES` nodes, no wind, airspace or terrain)."""
        return (
            self.n >= FAST_MATRIX_NODES
            and self.airspace is None
            and self.vertical is None
            and self.calm
        )

    def has_cost_matrix(self, k: int | None = None) -> bool:
        """Whether UAV ``k``'s cost matrix is computed already (:meth:`cost_matrix` is free)."""
        return self.uav_classes()[self._uav(k)] in self._cost_matrices

    @cached_property
    def _cost_matrices(self) -> dict[int, np.ndarray]:
        return {}

    def _build_cost_matrix(self, k: int, give_up: Callable[[], bool] | None = None) -> np.ndarray:
        n = self.n
        if n > DENSE_LIMIT:
            raise TooLargeError(
                f"a dense cost matrix of {n} nodes would need "
                f"{n**2 * 8 / 2**30:.1f} GiB; this method is limited to {DENSE_LIMIT} nodes"
            )
        matrix = np.empty((n, n), dtype=np.float64)
        rows = max(1, MATRIX_BLOCK // max(n, 1))
        ends = self.coords[None, :, :]
        still = self.still_air_matrix
        if still:
            from swarmsearch._matrix_kernel import still_air_rows

            coords = np.ascontiguousarray(self.coords, dtype=np.float64)
        # a block of rows stays in the caches: 3-4x faster than all legs in one broadcast
        # (2,000-5,000 nodes, calm and in wind; the same values)
        for top in range(0, n, rows):
            if give_up is not None and give_up():
                raise TimeoutError(f"the cost matrix of {n} nodes was given up {top / n:.0%} done")
            if still:
                still_air_rows(coords, float(self.speeds[k]), top, min(n, top + rows), matrix[top:])
                continue
            block = self.coords[top : top + rows, None, :]
            matrix[top : top + rows] = self.leg_times(block, ends, k)
        if self.airspace is not None and not np.all(np.isfinite(matrix)):
            i, j = (int(v[0]) for v in np.nonzero(~np.isfinite(matrix)))
            raise InvalidInstanceError(
                f"airspace: node {j} cannot be reached from node {i} without crossing a "
                "no-fly zone or leaving the flight region"
            )
        if self.waypoint_time:
            matrix += self.waypoint_time
            matrix[:, self.source] -= self.waypoint_time
            np.fill_diagonal(matrix, 0.0)
        matrix.flags.writeable = False
        return matrix

    def arc_cost(self, k: int, i: int, j: int) -> float:
        """Planner arc cost of ``(i, j)`` for UAV ``k``, as in :meth:`cost_matrix`."""
        if i == j:
            return 0.0
        extra = self.waypoint_time if j != self.source else 0.0
        return self.travel_time(i, j, k) + extra

    def distances_from_source(self) -> np.ndarray:
        """Euclidean distance in metres from the source to every node."""
        d = self.coords - self.coords[self.source]
        return np.hypot(d[:, 0], d[:, 1])

    def within_budget(self, time: float, k: int) -> bool:
        """Whether a flight of ``time`` seconds fits UAV ``k``'s budget (with tolerance)."""
        budget = self.budgets[k]
        return time <= budget + BUDGET_RTOL * max(budget, 1.0)

    # -- identity and changes ------------------------------------------------------------
    def replace(self, **changes: Any) -> Instance:
        """A copy with some fields changed (validated again).

        When the number of budgets changes, per-UAV fields that are the same for every
        UAV (speeds, take-off and landing times) follow the new fleet size; others must
        be given anew.
        """
        budgets = changes.get("budgets")
        if budgets is not None and len(budgets) != self.n_uavs:
            for field in ("speeds", "takeoff_time", "landing_time"):
                values = getattr(self, field)
                if field not in changes and len(set(values)) == 1:
                    changes[field] = [values[0]] * len(budgets)
            if "starts" not in changes and all(v == self.source for v in self.starts):
                changes["starts"] = None
        return dataclasses.replace(self, **changes)

    @cached_property
    def digest(self) -> str:
        """A short content hash, to tell whether a plan belongs to this instance."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    # -- JSON ----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready form documented in the README."""
        out: dict[str, Any] = {
            "nodes": self.coords.tolist(),
            "source": self.source,
            "speed": self.speed,
            "budgets": list(self.budgets),
        }
        if self.name:
            out["name"] = self.name
        if not np.all(self.scores == 1.0):
            out["scores"] = self.scores.tolist()
        if any(s != self.source for s in self.starts):
            out["starts"] = list(self.starts)
        if any(v != self.speed for v in self.speeds):
            out["speeds"] = list(self.speeds)
        if not self.calm:
            out["wind"] = list(self.wind)
        for field in ("takeoff_time", "landing_time"):
            values = getattr(self, field)
            if any(values):
                out[field] = values[0] if len(set(values)) == 1 else list(values)
        if self.waypoint_time:
            out["waypoint_time"] = self.waypoint_time
        for field in ("climb_rate", "descent_rate"):
            if getattr(self, field) is not None:
                out[field] = getattr(self, field)
        if self.frame is not None:
            out["frame"] = thaw(self.frame)
        if self.meta is not None:
            out["meta"] = thaw(self.meta)
        if self.airspace is not None:
            out["airspace"] = self.airspace.to_dict()
        return out

    @classmethod
    def from_dict(cls, data: Any) -> Instance:
        """Build an instance from its JSON form, validating every field."""
        if not isinstance(data, Mapping):
            raise InvalidInstanceError("an instance must be a JSON object")
        unknown = sorted(set(data) - set(_FIELDS))
        if unknown:
            raise InvalidInstanceError(
                f"unknown field {unknown[0]!r} (known fields: {', '.join(_FIELDS)})"
            )
        for required in ("nodes", "source", "speed", "budgets"):
            if required not in data:
                raise InvalidInstanceError(f"{required}: missing")
        return cls(
            coords=data["nodes"],
            source=data["source"],
            speed=data["speed"],
            budgets=data["budgets"],
            scores=data.get("scores"),
            starts=data.get("starts"),
            name=data.get("name", ""),
            frame=data.get("frame"),
            meta=data.get("meta"),
            speeds=data.get("speeds"),
            wind=data.get("wind"),
            takeoff_time=data.get("takeoff_time", 0.0),
            landing_time=data.get("landing_time", 0.0),
            waypoint_time=data.get("waypoint_time", 0.0),
            airspace=data.get("airspace"),
            climb_rate=data.get("climb_rate"),
            descent_rate=data.get("descent_rate"),
        )

    def save(self, path: str | Path) -> None:
        """Write the instance as JSON (atomically: a failed write leaves no half file)."""
        write_json_atomic(path, self.to_dict())

    @classmethod
    def load(cls, path: str | Path) -> Instance:
        """Read an instance file: our JSON format, or a TOP benchmark ``.txt`` file."""
        path = Path(path)
        if path.suffix.lower() == ".txt":
            from swarmsearch.top import read_top

            return read_top(path)
        data = read_json(path)
        try:
            return cls.from_dict(data)
        except InvalidInstanceError as err:
            raise InvalidInstanceError(f"{path}: {err}") from None

    def __repr__(self) -> str:
        return (
            f"Instance(name={self.name!r}, n={self.n}, source={self.source}, "
            f"speed={self.speed}, n_uavs={self.n_uavs})"
        )


# -- deep freezing ------------------------------------------------------------------------------
class FrozenDict(dict[str, Any]):
    """A ``dict`` that refuses changes (json and shapely still read it as a dict).

    Written here because the standard library has no frozen mapping that ``json``
    serialises (``types.MappingProxyType`` is not a ``dict``).
    """

    def _refuse(self, *_: Any, **__: Any) -> None:
        raise TypeError("this mapping is read-only (make a copy to change it)")

    __setitem__ = __delitem__ = _refuse
    clear = pop = popitem = setdefault = update = _refuse  # type: ignore[assignment]
    __ior__ = _refuse  # type: ignore[assignment]

    def __hash__(self) -> int:  # type: ignore[override]
        return id(self)

    def __reduce__(self) -> tuple[Any, ...]:
        # pickle (process pools, Dask) would refill a dict subclass through __setitem__
        return (_frozen_from_items, (list(self.items()),))


def _frozen_from_items(items: list[tuple[str, Any]]) -> FrozenDict:
    out = FrozenDict()
    for key, value in items:
        dict.__setitem__(out, key, value)
    return out


def freeze(value: Any, where: str = "value", finite: bool = True) -> Any:
    """A deep, read-only copy of JSON-like data (dicts -> FrozenDict, lists -> tuples).

    Raises
    ------
    InvalidInstanceError
        If the data holds something JSON cannot carry (or, with ``finite``, a
        non-finite number).
    """
    if isinstance(value, Mapping):
        out = FrozenDict()
        for key, item in value.items():
            if not isinstance(key, str):
                raise InvalidInstanceError(f"{where}: keys must be strings, got {key!r}")
            dict.__setitem__(out, key, freeze(item, f"{where}.{key}", finite))
        return out
    if isinstance(value, (list, tuple)):
        return tuple(freeze(item, f"{where}[{i}]", finite) for i, item in enumerate(value))
    if isinstance(value, np.ndarray):
        return freeze(value.tolist(), where, finite)
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        value = value.item()
    if finite and isinstance(value, float) and not math.isfinite(value):
        raise InvalidInstanceError(f"{where}: numbers must be finite, got {value!r}")
    if value is None or isinstance(value, (str, int, float, bool)):
        return value
    raise InvalidInstanceError(f"{where}: {type(value).__name__} is not JSON data")


def thaw(value: Any, json_safe: bool = False) -> Any:
    """A mutable deep copy of frozen data (FrozenDict -> dict, tuples -> lists).

    With ``json_safe``, non-finite numbers become ``None`` (JSON has none).
    """
    if isinstance(value, Mapping):
        return {key: thaw(item, json_safe) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [thaw(item, json_safe) for item in value]
    if json_safe and isinstance(value, float) and not math.isfinite(value):
        return None
    return value


# -- JSON helpers shared by instances and plans -----------------------------------------------
def read_json(path: str | Path) -> Any:
    """Read a JSON file, turning every failure into one clear :class:`SwarmSearchError`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SwarmSearchError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise SwarmSearchError(f"{path}: cannot read: {err}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise SwarmSearchError(
            f"{path}: not valid JSON (line {err.lineno}, column {err.colno}: {err.msg})"
        ) from None


def write_json_atomic(path: str | Path, data: Any) -> None:
    """Write JSON next to ``path`` and rename it into place, so no half file is left
    (:func:`swarmsearch.atomic.write_atomic`)."""
    from swarmsearch.atomic import write_atomic

    try:
        text = json.dumps(data, allow_nan=False)
    except ValueError as err:  # a NaN or infinity: JSON has none
        raise SwarmSearchError(f"{path}: cannot write: {err}") from None
    write_atomic(path, lambda f: f.write(text))


# -- validation ---------------------------------------------------------------------------------
def _finite(value: Any, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidInstanceError(f"{field}: must be a number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise InvalidInstanceError(f"{field}: must be finite, got {value!r}")
    return out


def _positive(value: Any, field: str) -> float:
    out = _finite(value, field)
    if out <= 0:
        raise InvalidInstanceError(f"{field}: must be positive, got {value!r}")
    return out


def _bounded(value: float, limit: float, field: str, unit: str) -> float:
    if value > limit:
        raise InvalidInstanceError(f"{field}: {value:g} {unit} is above the limit of {limit:g}")
    return value


def _seconds(value: Any, field: str) -> float:
    out = _finite(value, field)
    if out < 0:
        raise InvalidInstanceError(f"{field}: must not be negative, got {value!r}")
    return _bounded(out, MAX_SECONDS, field, "s")


def _per_uav(
    value: Any, count: int, field: str, default: float, positive: bool = False
) -> tuple[float, ...]:
    """One number per UAV: ``None`` -> default, a number -> for all, a list -> one each."""
    if value is None:
        return (default,) * count
    check = (lambda v, f: _bounded(_positive(v, f), MAX_SPEED, f, "m/s")) if positive else _seconds
    if isinstance(value, (str, bytes)):
        raise InvalidInstanceError(f"{field}: must be a number or a list, got {value!r}")
    if isinstance(value, (Sequence, np.ndarray)):
        if len(value) != count:
            raise InvalidInstanceError(
                f"{field}: has {len(value)} entries but there are {count} UAVs"
            )
        return tuple(check(v, f"{field}[{k}]") for k, v in enumerate(value))
    if positive:
        raise InvalidInstanceError(f"{field}: must be a list with one speed per UAV")
    return (check(value, field),) * count


def _rate(value: Any, field: str) -> float | None:
    if value is None:
        return None
    return _bounded(_positive(value, field), flight.MAX_VERTICAL_RATE, field, "m/s")


def _wind(value: Any, speeds: tuple[float, ...]) -> tuple[float, float]:
    if value is None:
        return (0.0, 0.0)
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise InvalidInstanceError("wind: must be a pair [wx, wy] in m/s")
    if len(value) != 2:
        raise InvalidInstanceError(f"wind: must be a pair [wx, wy], got {len(value)} numbers")
    wx, wy = (_finite(v, f"wind[{c}]") for c, v in enumerate(value))
    strength = math.hypot(wx, wy)
    slowest = min(speeds)
    if strength >= slowest:
        k = speeds.index(slowest)
        raise InvalidInstanceError(
            f"wind: {strength:g} m/s is at or above the airspeed of UAV {k + 1} "
            f"({slowest:g} m/s): it could not fly every leg"
        )
    return (wx + 0.0, wy + 0.0)


def _airspace(value: Any, xy: np.ndarray, source: int, starts: tuple[int, ...]) -> Airspace | None:
    if value is None:
        return None
    space = value if isinstance(value, Airspace) else Airspace.from_dict(value)
    # UAVs in flight (residual instances) may start anywhere; every other node is checked.
    fixed = np.setdiff1d(np.arange(len(xy)), [v for v in starts if v != source])
    space.check_points(xy[fixed], "nodes", fixed)
    return space


def _index(value: Any, n: int, field: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InvalidInstanceError(f"{field}: must be a node index (integer), got {value!r}")
    if not 0 <= int(value) < n:
        raise InvalidInstanceError(f"{field}: node {value} out of range (nodes 0..{n - 1})")
    return int(value)


def _coords(value: Any) -> np.ndarray:
    if isinstance(value, np.ndarray):
        arr = value.astype(np.float64, copy=True)
    else:
        if not isinstance(value, Sequence) or isinstance(value, (str, bytes)):
            raise InvalidInstanceError("nodes: must be a list of [x, y] pairs")
        for i, row in enumerate(value):
            if (
                not isinstance(row, (Sequence, np.ndarray))
                or isinstance(row, (str, bytes))
                or len(row) != 2
            ):
                raise InvalidInstanceError(f"nodes[{i}]: must be a pair [x, y], got {row!r}")
            for c, v in enumerate(row):
                _finite(v, f"nodes[{i}][{c}]")
        arr = np.array(value, dtype=np.float64).reshape(-1, 2) if len(value) else np.empty((0, 2))
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InvalidInstanceError(f"nodes: must have shape (n, 2), got {arr.shape}")
    if len(arr) == 0:
        raise InvalidInstanceError("nodes: the node list is empty")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
        raise InvalidInstanceError(f"nodes[{bad}]: coordinates must be finite")
    arr.flags.writeable = False
    return arr


def _budgets(value: Any) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise InvalidInstanceError("budgets: must be a list of flight times in seconds")
    if len(value) == 0:
        raise InvalidInstanceError("budgets: at least one UAV is needed")
    out = []
    for k, v in enumerate(value):
        b = _finite(v, f"budgets[{k}]")
        if b < 0:
            raise InvalidInstanceError(f"budgets[{k}]: must not be negative, got {v!r}")
        out.append(b)
    return tuple(out)


def _scores(value: Any, n: int) -> np.ndarray:
    if value is None:
        arr = np.ones(n)
    else:
        if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
            raise InvalidInstanceError("scores: must be a list of numbers, one per node")
        if len(value) != n:
            raise InvalidInstanceError(f"scores: has {len(value)} entries but there are {n} nodes")
        arr = np.array([_finite(v, f"scores[{i}]") for i, v in enumerate(value)], dtype=np.float64)
        if np.any(arr < 0):
            bad = int(np.flatnonzero(arr < 0)[0])
            raise InvalidInstanceError(f"scores[{bad}]: must not be negative")
    arr.flags.writeable = False
    return arr
