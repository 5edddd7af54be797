"""The answer: one tour per UAV, and every figure about it computed from the instance.

A :class:`Plan` never trusts the planner that made it: tour times, the visited set,
coverage, score and the list of violations are all recomputed here from the
instance's flight times. The checks are written independently of every planner.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from swarmsearch.errors import InvalidInstanceError, InvalidPlanError
from swarmsearch.instance import Instance, freeze, read_json, thaw, write_json_atomic


@dataclasses.dataclass(frozen=True, eq=False, init=False)
class Plan:
    """One tour per UAV for an instance.

    Parameters
    ----------
    instance
        The instance the plan was made for (embedded when saved).
    tours
        Tour ``k`` is a list of node indices from UAV ``k``'s start to the source,
        e.g. ``[s, 4, 7, s]``; a UAV that stays home flies ``[s, s]``.
    algorithm
        Name of the planner that made it.
    runtime
        Wall-clock planning time in seconds, measured by the front door.
    info
        What the planner reports about itself (status, bound, ...), for display only.
    """

    instance: Instance
    tours: tuple[tuple[int, ...], ...]
    algorithm: str
    runtime: float | None
    info: Mapping[str, Any]

    def __init__(
        self,
        instance: Instance,
        tours: Sequence[Sequence[int]],
        algorithm: str = "",
        runtime: float | None = None,
        info: Mapping[str, Any] | None = None,
    ) -> None:
        inst = instance
        if not isinstance(tours, Sequence) or isinstance(tours, (str, bytes)):
            raise InvalidPlanError("tours: must be a list of tours")
        if len(tours) != inst.n_uavs:
            raise InvalidPlanError(
                f"tours: the plan has {len(tours)} tours but the instance has {inst.n_uavs} UAVs"
            )
        clean_tours = []
        for k, tour in enumerate(tours):
            if isinstance(tour, (str, bytes)) or not isinstance(tour, (Sequence, np.ndarray)):
                raise InvalidPlanError(f"tours[{k}]: must be a list of node indices")
            clean = []
            for v in tour:
                if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                    raise InvalidPlanError(f"tours[{k}]: {v!r} is not a node index")
                if not 0 <= int(v) < inst.n:
                    raise InvalidPlanError(f"tours[{k}]: unknown node {v} (nodes 0..{inst.n - 1})")
                clean.append(int(v))
            if not clean:
                raise InvalidPlanError(f"tours[{k}]: empty tour")
            clean_tours.append(tuple(clean))
        object.__setattr__(self, "instance", instance)
        object.__setattr__(self, "tours", tuple(clean_tours))
        object.__setattr__(self, "algorithm", algorithm)
        object.__setattr__(self, "runtime", runtime)
        try:
            frozen_info = freeze(info or {}, "info", finite=False)
        except InvalidInstanceError as err:
            raise InvalidPlanError(str(err)) from None
        object.__setattr__(self, "info", frozen_info)

    # -- figures, all computed from the instance -------------------------------------------
    @cached_property
    def tour_times(self) -> np.ndarray:
        """Flight time of each tour in seconds (:meth:`Instance.tour_time`: take-off, legs
        in the wind at the UAV's speed, waypoint overheads, landing)."""
        times = np.array([self.instance.tour_time(k, t) for k, t in enumerate(self.tours)])
        times.flags.writeable = False
        return times

    @property
    def total_time(self) -> float:
        """Sum of the tour times in seconds (P1's objective)."""
        return float(self.tour_times.sum())

    @property
    def makespan(self) -> float:
        """Time until the last UAV is home, in seconds."""
        return float(self.tour_times.max())

    @cached_property
    def arrival_times(self) -> tuple[np.ndarray, ...]:
        """Per tour, the seconds from the mission's start until the UAV reaches each entry.

        Entry 0 is at 0; a tour that flies first takes off (``takeoff_time``), then each
        entry is reached after the legs before it (:meth:`Instance.leg_times`, in the
        wind at the UAV's speed) and the ``waypoint_time`` of every earlier arrival
        (:meth:`Instance.arrivals`). A tour that never leaves the source is at 0 throughout.
        """
        inst = self.instance
        out = []
        for k, tour in enumerate(self.tours):
            idx = np.asarray(tour, dtype=np.intp)
            times = np.zeros(len(idx))
            if inst.flies(tour) and len(idx) > 1:
                legs = inst.leg_times(inst.coords[idx[:-1]], inst.coords[idx[1:]], k)
                later = idx[1:]
                overhead = np.where((later != inst.source) & (later != idx[:-1]), 1.0, 0.0)
                # an arrival's own overhead is spent after the UAV has reached it
                spent = inst.waypoint_time * np.concatenate(([0.0], np.cumsum(overhead)[:-1]))
                times[1:] = inst.takeoff_time[k] + np.cumsum(legs) + spent
            times.flags.writeable = False
            out.append(times)
        return tuple(out)

    @cached_property
    def first_sight(self) -> np.ndarray:
        """Seconds until each node is first reached by any UAV (``nan`` if never; the
        source and the start nodes at 0)."""
        inst = self.instance
        seen = np.full(inst.n, np.nan)
        for tour, times in zip(self.tours, self.arrival_times):
            for v, t in zip(tour, times):
                if not t >= seen[v]:  # also when seen[v] is nan
                    seen[v] = t
        seen[inst.source] = 0.0
        seen[list(inst.starts)] = 0.0
        seen.flags.writeable = False
        return seen

    def _searched(self) -> np.ndarray:
        """The visited waypoints that are searched: neither the source nor a start node."""
        inst = self.instance
        fixed = {inst.source, *inst.starts}
        return np.array([v for v in self.visited.tolist() if v not in fixed], dtype=np.intp)

    @property
    def last_sight(self) -> float:
        """Seconds until the last visited waypoint is first reached (the search's makespan;
        0 when no waypoint is visited). :attr:`makespan` is when the last UAV is home."""
        nodes = self._searched()
        return float(self.first_sight[nodes].max()) if len(nodes) else 0.0

    @property
    def latency(self) -> float:
        """Score-weighted mean of :attr:`first_sight` over the visited waypoints (source and
        start nodes excluded; plain mean if their scores are all 0; ``nan`` if none).

        With scores as the probability that the person is at a node, this is the
        expected time to find them, given that they are on the plan.
        """
        nodes = self._searched()
        if not len(nodes):
            return float("nan")
        weights = self.instance.scores[nodes]
        times = self.first_sight[nodes]
        if weights.sum() <= 0:
            return float(times.mean())
        return float(np.dot(weights, times) / weights.sum())

    @cached_property
    def visited(self) -> np.ndarray:
        """Sorted distinct nodes on the tours (starts and source included)."""
        return np.unique(np.concatenate([np.asarray(t, dtype=np.intp) for t in self.tours]))

    @property
    def coverage(self) -> float:
        """Fraction of the instance's nodes visited, the source included."""
        return len(self.visited) / self.instance.n

    @property
    def score(self) -> float:
        """Total score of the distinct nodes visited."""
        return float(self.instance.scores[self.visited].sum())

    def violations(self) -> list[str]:
        """Every way the plan breaks the instance's rules (empty when feasible)."""
        inst = self.instance
        out = []
        for k, tour in enumerate(self.tours):
            if len(tour) < 2:
                out.append(
                    f"UAV {k + 1}: a tour needs at least its start and the source, got {list(tour)}"
                )
            if tour[0] != inst.starts[k]:
                out.append(
                    f"UAV {k + 1}: starts at node {tour[0]}, not at its start node {inst.starts[k]}"
                )
            if tour[-1] != inst.source:
                out.append(f"UAV {k + 1}: ends at node {tour[-1]}, not at the source {inst.source}")
            time = float(self.tour_times[k])
            if not inst.within_budget(time, k):
                out.append(
                    f"UAV {k + 1}: flies {time:.3f} s, over its budget of {inst.budgets[k]:.3f} s"
                )
        return out

    def is_feasible(self) -> bool:
        """Whether the plan breaks no rule of its instance."""
        return not self.violations()

    def figures(self) -> dict[str, Any]:
        """The computed figures as a JSON-ready dict."""
        return {
            "tour_times": self.tour_times.tolist(),
            "budgets": list(self.instance.budgets),
            "total_time": self.total_time,
            "makespan": self.makespan,
            "last_sight": self.last_sight,
            "latency": self.latency if np.isfinite(self.latency) else None,
            "visited": len(self.visited),
            "nodes": self.instance.n,
            "coverage": self.coverage,
            "score": self.score,
            "feasible": self.is_feasible(),
            "violations": self.violations(),
        }

    # -- JSON --------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON form: algorithm, tours, computed figures and the embedded instance."""
        return {
            "algorithm": self.algorithm,
            "tours": [list(t) for t in self.tours],
            "runtime": self.runtime,
            **self.figures(),
            "info": thaw(self.info, json_safe=True),
            "instance_digest": self.instance.digest,
            "instance": self.instance.to_dict(),
        }

    @classmethod
    def from_dict(cls, data: Any, instance: Instance | None = None) -> Plan:
        """Rebuild a plan; its figures are recomputed, never read back."""
        if not isinstance(data, Mapping):
            raise InvalidPlanError("a plan must be a JSON object")
        if "tours" not in data:
            raise InvalidPlanError("tours: missing")
        embedded = data.get("instance")
        if embedded is not None:
            try:
                own = Instance.from_dict(embedded)
            except InvalidInstanceError as err:
                raise InvalidPlanError(f"instance: {err}") from None
            if instance is not None and own.digest != instance.digest:
                raise InvalidPlanError(
                    "the plan was made for another instance than the one given "
                    f"(digest {own.digest} vs {instance.digest})"
                )
            instance = own
        if instance is None:
            raise InvalidPlanError("the plan embeds no instance: give the instance file too")
        digest = data.get("instance_digest")
        if embedded is None and digest is not None and digest != instance.digest:
            raise InvalidPlanError(
                f"the plan was made for another instance than the one given "
                f"(digest {digest} vs {instance.digest})"
            )
        runtime = data.get("runtime")
        info = data.get("info") or {}
        if not isinstance(info, Mapping):
            raise InvalidPlanError("info: must be an object")
        return cls(
            instance=instance,
            tours=data["tours"],
            algorithm=str(data.get("algorithm", "")),
            runtime=float(runtime) if isinstance(runtime, (int, float)) else None,
            info=info,
        )

    def save(self, path: str | Path) -> None:
        """Write the plan as JSON (atomically)."""
        write_json_atomic(path, self.to_dict())

    @classmethod
    def load(cls, path: str | Path, instance: Instance | None = None) -> Plan:
        """Read a plan file written by :meth:`save`."""
        path = Path(path)
        try:
            return cls.from_dict(read_json(path), instance)
        except InvalidPlanError as err:
            raise InvalidPlanError(f"{path}: {err}") from None

    def __repr__(self) -> str:
        return (
            f"Plan(algorithm={self.algorithm!r}, uavs={len(self.tours)}, "
            f"coverage={self.coverage:.3f}, feasible={self.is_feasible()})"
        )
