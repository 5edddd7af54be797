"""The search problem: waypoints, a source, a speed and one flight-time budget per UAV.

An :class:`Instance` is immutable and knows nothing of planners. Every flight time
in swarmsearch comes from :meth:`Instance.travel_times` (euclidean distance divided
by the speed), so planners, plan checks, metrics and exports agree to the last bit.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from swarmsearch.errors import InvalidInstanceError, SwarmSearchError, TooLargeError

#: Largest instance for which :meth:`Instance.cost_matrix` builds a dense n x n matrix
#: (8 bytes per entry: 10,000 nodes is 800 MB).
DENSE_LIMIT = 10_000

#: Relative tolerance on budgets when checking a plan: planners add arc times in
#: a different order than the checker, which changes the last bits of a sum.
BUDGET_RTOL = 1e-9

_FIELDS = ("nodes", "source", "speed", "budgets", "name", "scores", "starts", "frame", "meta")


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
        Cruise speed ``v`` in m/s; the arc cost is ``distance / speed`` seconds.
    budgets
        Flight-time budget ``B(k)`` of each UAV in seconds.
    scores
        Score of each node (default 1: the objective is plain coverage).
    starts
        Start node of each UAV (default the source). A UAV already in flight
        starts where it is and still ends at the source.
    name
        Free-form label.
    frame
        Optional geographic frame (how local metres map to latitude/longitude).
    meta
        Optional free-form, JSON-serialisable metadata (e.g. generator settings).

    Examples
    --------
    >>> inst = Instance([[0, 0], [30, 40]], source=0, speed=10.0, budgets=[60.0])
    >>> inst.travel_time(0, 1)
    5.0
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
        values: tuple[tuple[str, Any], ...] = (
            ("coords", xy),
            ("source", s),
            ("speed", _positive(speed, "speed")),
            ("budgets", fleet),
            ("scores", _scores(scores, n)),
            ("starts", begin),
            ("name", name),
            ("frame", frame),
            ("meta", meta),
        )
        for field, value in values:
            object.__setattr__(self, field, value)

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

    # -- flight times ----------------------------------------------------------------------
    def travel_times(self, i: int, js: np.ndarray | Sequence[int] | None = None) -> np.ndarray:
        """Flight times in seconds from node ``i`` to nodes ``js`` (default: all nodes)."""
        other = self.coords if js is None else self.coords[np.asarray(js, dtype=np.intp)]
        d = other - self.coords[i]
        return np.hypot(d[:, 0], d[:, 1]) / self.speed

    def travel_time(self, i: int, j: int) -> float:
        """Flight time in seconds of the arc ``(i, j)``."""
        d = self.coords[j] - self.coords[i]
        return float(np.hypot(d[0], d[1]) / self.speed)

    def path_time(self, nodes: Sequence[int] | np.ndarray) -> float:
        """Flight time in seconds along ``nodes`` in order (0 for fewer than two)."""
        idx = np.asarray(nodes, dtype=np.intp)
        if len(idx) < 2:
            return 0.0
        d = np.diff(self.coords[idx], axis=0)
        return float(np.sum(np.hypot(d[:, 0], d[:, 1]) / self.speed))

    def cost_matrix(self) -> np.ndarray:
        """The dense matrix of flight times, computed once (read-only).

        Raises
        ------
        TooLargeError
            If the instance has more than :data:`DENSE_LIMIT` nodes.
        """
        return self._cost_matrix

    @cached_property
    def _cost_matrix(self) -> np.ndarray:
        if self.n > DENSE_LIMIT:
            raise TooLargeError(
                f"a dense cost matrix of {self.n} nodes would need "
                f"{self.n**2 * 8 / 2**30:.1f} GiB; this method is limited to {DENSE_LIMIT} nodes"
            )
        d = self.coords[:, None, :] - self.coords[None, :, :]
        matrix = np.hypot(d[..., 0], d[..., 1]) / self.speed
        matrix.flags.writeable = False
        return matrix

    def distances_from_source(self) -> np.ndarray:
        """Euclidean distance in metres from the source to every node."""
        return self.travel_times(self.source) * self.speed

    def within_budget(self, time: float, k: int) -> bool:
        """Whether a flight of ``time`` seconds fits UAV ``k``'s budget (with tolerance)."""
        budget = self.budgets[k]
        return time <= budget + BUDGET_RTOL * max(budget, 1.0)

    # -- identity and changes ------------------------------------------------------------
    def replace(self, **changes: Any) -> Instance:
        """A copy with some fields changed (validated again)."""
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
        if self.frame is not None:
            out["frame"] = dict(self.frame)
        if self.meta is not None:
            out["meta"] = dict(self.meta)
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
    """Write JSON next to ``path`` and rename it into place, so no half file is left."""
    path = Path(path)
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(json.dumps(data, allow_nan=False), encoding="utf-8")
        tmp.replace(path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise SwarmSearchError(f"{path}: cannot write: {err}") from None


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
