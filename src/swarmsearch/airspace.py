"""Airspace: legs routed around no-fly zones and kept inside the flight region.

An :class:`Airspace` holds, in an instance's local metres, the *buffered* no-fly zones
(each zone already grown by the margin a UAV must keep from it) and optionally the
*flight region* a UAV must stay inside (the search area plus a margin and the launch
point). A straight leg that enters a zone or leaves the region is *blocked*; it is then
flown along the shortest polyline that does neither (:class:`Router`).

How the route is found
----------------------
The classic shortest path among polygonal obstacles: a path bends only at convex
obstacle vertices, and only where it is tangent to the obstacle there, so the
*reduced visibility graph* - every pair of convex vertices whose joining segment is
tangent at both ends and crosses no obstacle - holds every shortest path. The region
becomes obstacles too: the pockets between it and its convex hull (and its holes),
so a segment between two points of the region stays in it exactly when it crosses no
pocket. All-pairs shortest paths on that graph are computed once
(:func:`scipy.sparse.csgraph.shortest_path`); a blocked leg ``a -> b`` is then
``min |a u| + D(u, v) + |v b|`` over the vertices ``u`` seen from ``a`` (tangentially)
and ``v`` seen from ``b`` - two small min-plus steps, vectorised. Only blocked legs
are routed; the others keep the straight leg and its exact time.

Routes are chosen by length (the same via-points for every UAV and any wind); their
time is the sum of the sub-legs' times in the flight model (:func:`flight.leg_times`),
always added in the same order, so the cost matrix, a tour's time and a single
:meth:`Router.leg_times` call agree to the last bit.

Why the segment tests are hand-written: shapely's vectorised ``intersects`` (with or
without an ``STRtree``) takes 1-4 s for the 160,000 legs of a 600-waypoint instance
against 10 zones, above the 1 s budget; a bounding-circle filter followed by numpy
segment/edge orientation tests takes a fraction of that. Each obstacle is tested
shrunk by :data:`EPS` so that a leg along an edge or through a vertex of a buffered zone
(every route does that) is not blocked by rounding.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import math
from collections.abc import Mapping, Sequence
from functools import cached_property
from typing import Any

import numpy as np
import shapely
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.polygon import orient

from swarmsearch import _airspace_kernels as kernels
from swarmsearch import flight
from swarmsearch.errors import InvalidInstanceError

logger = logging.getLogger("swarmsearch")

#: Obstacles are tested shrunk by this many metres: touching a buffered zone is allowed.
EPS = 1e-3
#: Points this close (metres) to an obstacle's outline are routed from this far out of it.
ON_OUTLINE = 1e-2
#: Largest coordinate (metres) and vertex count the loader accepts.
MAX_COORD = 1e7
MAX_VERTICES = 200_000
#: Largest margin in metres.
MAX_MARGIN = 1e5


@dataclasses.dataclass(frozen=True, eq=False)
class Airspace:
    """Buffered no-fly zones and the flight region, in local metres.

    Parameters
    ----------
    zones
        The no-fly zones, each already buffered by ``margin`` (a leg may touch them,
        never enter). Holes are filled: a UAV cannot reach a hole without crossing.
    region
        Where UAVs may fly (legs and waypoints), or ``None`` for anywhere.
    margin
        The margin in metres the zones were buffered with (for the record).
    """

    zones: tuple[Polygon, ...]
    region: Polygon | MultiPolygon | None = None
    margin: float = 0.0

    # -- JSON ----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """``{"margin": m, "zones": [ring, ...], "region": [[ring, ...], ...] | null}``.

        A ring is a list of ``[x, y]`` pairs, closed (the first repeated last); the
        region is a list of polygons, each its exterior ring then its holes.
        """
        out: dict[str, Any] = {
            "margin": self.margin,
            "zones": [_ring(orient(z, 1.0).exterior) for z in self.zones],
        }
        if self.region is not None:
            oriented = [orient(p, 1.0) for p in _polygons(self.region)]
            out["region"] = [
                [_ring(p.exterior), *(_ring(r) for r in p.interiors)] for p in oriented
            ]
        return out

    @classmethod
    def from_dict(cls, data: Any) -> Airspace:
        """Read and validate the JSON form (:meth:`to_dict`)."""
        if not isinstance(data, Mapping):
            raise InvalidInstanceError("airspace: must be an object")
        unknown = sorted(set(data) - {"margin", "zones", "region"})
        if unknown:
            raise InvalidInstanceError(f"airspace: unknown field {unknown[0]!r}")
        margin = data.get("margin", 0.0)
        if isinstance(margin, bool) or not isinstance(margin, (int, float)):
            raise InvalidInstanceError(f"airspace.margin: must be a number, got {margin!r}")
        if not (math.isfinite(margin) and 0 <= margin <= MAX_MARGIN):
            raise InvalidInstanceError(
                f"airspace.margin: must be between 0 and {MAX_MARGIN:g} m, got {margin!r}"
            )
        zones_in = data.get("zones", [])
        if not isinstance(zones_in, list):
            raise InvalidInstanceError("airspace.zones: must be a list of rings")
        budget = [MAX_VERTICES]
        zones = tuple(
            _polygon([ring], f"airspace.zones[{i}]", budget) for i, ring in enumerate(zones_in)
        )
        region = None
        if data.get("region") is not None:
            parts = data["region"]
            if not isinstance(parts, list) or not parts:
                raise InvalidInstanceError("airspace.region: must be a non-empty list of polygons")
            polys = [_polygon(p, f"airspace.region[{i}]", budget) for i, p in enumerate(parts)]
            region = polys[0] if len(polys) == 1 else MultiPolygon(polys)
            if not region.is_valid:
                raise InvalidInstanceError("airspace.region: its polygons overlap")
        return cls(zones=zones, region=region, margin=float(margin))

    @classmethod
    def build(
        cls,
        zones: Polygon | MultiPolygon | None,
        margin: float,
        region: Polygon | MultiPolygon | None = None,
        quad_segs: int = 2,
    ) -> Airspace:
        """The airspace of raw zones (local metres) kept ``margin`` metres away.

        The rounded corners of a buffer are chords inside the true circle, so the
        buffer distance starts at ``margin / cos(pi / (4 q))`` (``q = quad_segs``
        segments per quarter circle) and grows until the buffered outline is at least
        ``margin`` from every zone (measured by shapely). Overlapping results merge.
        """
        out: list[Polygon] = []
        if zones is not None and not zones.is_empty:
            raw = shapely.union_all(_polygons(zones))
            grow = margin / math.cos(math.pi / (4 * quad_segs)) if margin > 0 else 0.0
            for _ in range(8):
                grown = shapely.union_all(
                    [p.buffer(grow, quad_segs=quad_segs) for p in _polygons(raw)]
                )
                clear = grown.boundary.distance(raw)
                if margin <= 0 or clear >= margin:
                    break
                grow *= margin / clear * (1.0 + 1e-9)
            out = [orient(Polygon(p.exterior), 1.0) for p in _polygons(grown)]
        return cls(zones=tuple(out), region=region, margin=float(margin))

    @cached_property
    def router(self) -> Router:
        """The :class:`Router` of this airspace, built on first use and kept."""
        return Router(self)

    # -- point tests ---------------------------------------------------------------------
    def inside_zone(self, xy: np.ndarray) -> np.ndarray:
        """For each point ``(m, 2)``, the index of the zone whose interior holds it, or -1."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        out = np.full(len(xy), -1, dtype=np.intp)
        for i, zone in enumerate(self.zones):
            hit = shapely.contains_xy(zone.buffer(-EPS, join_style="mitre"), xy[:, 0], xy[:, 1])
            out[(out < 0) & hit] = i
        return out

    def outside_region(self, xy: np.ndarray) -> np.ndarray:
        """For each point ``(m, 2)``, whether it lies outside the flight region."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if self.region is None:
            return np.zeros(len(xy), dtype=bool)
        grown = self.region.buffer(EPS, join_style="mitre")
        return ~shapely.contains_xy(grown, xy[:, 0], xy[:, 1])

    def check_points(
        self, xy: np.ndarray, what: str = "nodes", index: np.ndarray | None = None
    ) -> None:
        """Refuse points inside a zone or outside the region (one clear message).

        ``index`` gives the number each point is named by (default its position).
        """
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        names = np.arange(len(xy)) if index is None else np.asarray(index)
        zone = self.inside_zone(xy)
        if np.any(zone >= 0):
            i = int(np.flatnonzero(zone >= 0)[0])
            raise InvalidInstanceError(
                f"{what}[{names[i]}] lies inside no-fly zone {zone[i] + 1} (buffered by "
                f"{self.margin:g} m): no leg can reach it"
            )
        out = self.outside_region(xy)
        if np.any(out):
            i = int(np.flatnonzero(out)[0])
            raise InvalidInstanceError(f"{what}[{names[i]}] lies outside the flight region")


def _ring(ring: Any) -> list[list[float]]:
    return [[float(x), float(y)] for x, y in ring.coords]


def _polygons(geom: Any) -> list[Polygon]:
    if geom is None or geom.is_empty:
        return []
    if isinstance(geom, Polygon):
        return [geom]
    return [g for g in getattr(geom, "geoms", []) if isinstance(g, Polygon) and not g.is_empty]


def _polygon(rings: Any, where: str, budget: list[int]) -> Polygon:
    """A validated polygon from a list of rings (exterior first)."""
    if not isinstance(rings, list) or not rings:
        raise InvalidInstanceError(f"{where}: must be a list of rings of [x, y] pairs")
    arrays = []
    for r, ring in enumerate(rings):
        label = f"{where}" if len(rings) == 1 else f"{where} ring {r}"
        if not isinstance(ring, list) or len(ring) < 3:
            raise InvalidInstanceError(f"{label}: a ring needs at least 3 [x, y] pairs")
        budget[0] -= len(ring)
        if budget[0] < 0:
            raise InvalidInstanceError(f"airspace: more than {MAX_VERTICES} vertices")
        for i, pos in enumerate(ring):
            if (
                not isinstance(pos, (list, tuple))
                or len(pos) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in pos)
                or not all(math.isfinite(v) and abs(v) <= MAX_COORD for v in pos)
            ):
                raise InvalidInstanceError(
                    f"{label}[{i}]: must be a pair of finite numbers within "
                    f"{MAX_COORD:g} m, got {pos!r}"
                )
        arrays.append(np.asarray(ring, dtype=np.float64))
    poly = Polygon(arrays[0], arrays[1:])
    if not poly.is_valid:
        raise InvalidInstanceError(f"{where}: invalid polygon ({shapely.is_valid_reason(poly)})")
    if poly.is_empty or poly.area <= 0:
        raise InvalidInstanceError(f"{where}: the polygon has no area")
    return orient(poly, 1.0)


# -- routing --------------------------------------------------------------------------------
@dataclasses.dataclass
class _Obstacles:
    """Obstacle rings shrunk by EPS (closed vertex lists) with bounding circles."""

    ring_xy: np.ndarray  # (M, 2) every ring's vertices, each ring closed
    start: np.ndarray  # (R,) first vertex of each ring in ring_xy
    stop: np.ndarray  # (R,) one past its last (repeated first) vertex
    centre: np.ndarray  # (R, 2)
    radius: np.ndarray  # (R,)
    union: Any  # shapely geometry of all of them (point tests)


def _obstacle_rings(airspace: Airspace) -> list[Polygon]:
    """Every polygon a leg must not enter: zones, the region's pockets and holes."""
    polys = [Polygon(z.exterior) for z in airspace.zones]
    if airspace.region is not None:
        # The pockets between the region and its convex hull, pushed 1 m beyond the
        # hull: a segment between two points of the region leaves it exactly when it
        # enters a pocket (a pocket's hull edge is outside the region, so it must not
        # be shrunk onto the region's side). Pockets that merge may enclose the region:
        # their holes are kept, and every ring (outer or hole) is an obstacle outline.
        region = airspace.region
        pockets = region.convex_hull.difference(region)
        grown = shapely.union_all(
            [p.buffer(1.0, join_style="mitre") for p in _polygons(pockets) if p.area > EPS]
        )
        polys += _polygons(grown.difference(region)) if not grown.is_empty else []
    return [orient(p, 1.0) for p in polys]


def _shrunk_edges(polys: Sequence[Polygon]) -> _Obstacles:
    rings, start, stop, centre, radius, shrunk = [], [], [], [], [], []
    count = 0
    for poly in polys:
        small = poly.buffer(-EPS, join_style="mitre")
        for part in _polygons(small):
            shrunk.append(part)
            for outline in (part.exterior, *part.interiors):
                ring = np.asarray(outline.coords, dtype=np.float64)
                lo, hi = ring.min(axis=0), ring.max(axis=0)
                mid = (lo + hi) / 2.0
                rings.append(ring)
                start.append(count)
                count += len(ring)
                stop.append(count)
                centre.append(mid)
                radius.append(float(np.max(np.hypot(*(ring - mid).T))) + EPS)
    return _Obstacles(
        ring_xy=np.vstack(rings) if rings else np.empty((0, 2)),
        start=np.asarray(start, dtype=np.intp),
        stop=np.asarray(stop, dtype=np.intp),
        centre=np.asarray(centre, dtype=np.float64).reshape(-1, 2),
        radius=np.asarray(radius, dtype=np.float64),
        union=shapely.union_all(shrunk) if shrunk else None,
    )


def _cross(ax: Any, ay: Any, bx: Any, by: Any) -> Any:
    return ax * by - ay * bx


def _blocked(obs: _Obstacles, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Whether each segment ``p[i] q[i]`` crosses an edge of a (shrunk) obstacle."""
    if len(p) == 0 or len(obs.start) == 0:
        return np.zeros(len(p), dtype=bool)
    return kernels.blocked(
        np.ascontiguousarray(p, dtype=np.float64),
        np.ascontiguousarray(q, dtype=np.float64),
        obs.ring_xy,
        obs.start,
        obs.stop,
        obs.centre,
        obs.radius,
    )


class Router:
    """Shortest legs around an :class:`Airspace` (built once per instance, then cached).

    Examples
    --------
    >>> from shapely.geometry import box
    >>> router = Router(Airspace.build(box(-10, -10, 10, 10), margin=0.0))
    >>> router.route([-20.0, 0.0], [20.0, 0.0]).tolist()  # around the square's corners
    [[-10.0, -10.0], [10.0, -10.0]]
    >>> round(float(router.leg_times([[-20.0, 0.0]], [[20.0, 0.0]], 1.0, (0.0, 0.0))[0]), 3)
    48.284
    """

    def __init__(self, airspace: Airspace) -> None:
        self.airspace = airspace
        polys = _obstacle_rings(airspace)
        self._obs = _shrunk_edges(polys)
        self._outline = shapely.union_all(polys) if polys else None
        if self._outline is not None:
            shapely.prepare(self._outline)
        if self._obs.union is not None:
            shapely.prepare(self._obs.union)
        region = airspace.region
        self._region = None if region is None else region.buffer(EPS, join_style="mitre")
        if self._region is not None:
            shapely.prepare(self._region)
        verts, prev, nxt = [], [], []
        # Oriented rings have the obstacle on their left (outer rings counter-clockwise,
        # holes clockwise): a left turn is a vertex where the obstacle is convex.
        outlines = [o for poly in polys for o in (poly.exterior, *poly.interiors)]
        for outline in outlines:
            ring = np.asarray(outline.coords)[:-1]
            before, after = np.roll(ring, 1, axis=0), np.roll(ring, -1, axis=0)
            turn = _cross(*(ring - before).T, *(after - ring).T)
            convex = turn > 0
            verts.append(ring[convex])
            prev.append(before[convex])
            nxt.append(after[convex])
        v = np.vstack(verts) if verts else np.empty((0, 2))
        keep = ~self._invalid(v)
        self.vertices = np.ascontiguousarray(v[keep])
        self._prev = np.ascontiguousarray((np.vstack(prev) if prev else np.empty((0, 2)))[keep])
        self._next = np.ascontiguousarray((np.vstack(nxt) if nxt else np.empty((0, 2)))[keep])
        self._build_graph()
        self._times: dict[tuple[Any, ...], np.ndarray] = {}

    # -- the graph -----------------------------------------------------------------------
    def _invalid(self, xy: np.ndarray) -> np.ndarray:
        """Points inside an obstacle or outside the region (no leg can start there)."""
        if len(xy) == 0:
            return np.zeros(0, dtype=bool)
        bad = np.zeros(len(xy), dtype=bool)
        if self._region is not None:
            bad |= ~shapely.contains_xy(self._region, xy[:, 0], xy[:, 1])
        if self._obs.union is not None:
            bad |= shapely.contains_xy(self._obs.union, xy[:, 0], xy[:, 1])
        return bad

    def _obstacle_args(self) -> tuple[np.ndarray, ...]:
        o = self._obs
        return (o.ring_xy, o.start, o.stop, o.centre, o.radius)

    def _build_graph(self) -> None:
        n = len(self.vertices)
        if n == 0:
            i = j = np.zeros(0, dtype=np.intp)
        else:
            i, j = kernels.graph_edges(
                self.vertices, self._prev, self._next, *self._obstacle_args()
            )
        length = np.hypot(*(self.vertices[j] - self.vertices[i]).T)
        graph = csr_matrix((length, (i, j)), shape=(n, n))
        if n:
            dist, pred = shortest_path(graph, method="D", directed=False, return_predecessors=True)
            self._dist = np.ascontiguousarray(dist)
            self._pred = np.ascontiguousarray(pred, dtype=np.intp)
        else:
            self._dist = np.zeros((0, 0))
            self._pred = np.zeros((0, 0), dtype=np.intp)
        self.edges = len(i)

    def _graph_times(
        self, airspeed: float, wind: tuple[float, float], vertical: flight.Vertical | None
    ) -> np.ndarray:
        """``T[u, v]``: time along the graph's shortest path from ``u`` to ``v``, the sum
        of its edges' times (:func:`flight.segment_times`) in path order."""
        key = (float(airspeed), float(wind[0]), float(wind[1]), vertical and vertical.key)
        cached = self._times.get(key)
        if cached is not None:
            return cached
        v = self.vertices
        edge_time = flight.segment_times(v[:, None, :], v[None, :, :], airspeed, wind, vertical)
        order = np.argsort(self._dist, axis=1, kind="stable")
        t = kernels.path_times(order, self._pred, np.ascontiguousarray(edge_time))
        t.flags.writeable = False
        self._times[key] = t
        return t

    # -- points --------------------------------------------------------------------------
    def _sight(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For each point, the graph vertices it sees tangentially and their distances.

        Returns ``(idx, dist)`` of shape ``(m, w)``, padded with index 0 and distance inf.
        """
        m, n = len(pts), len(self.vertices)
        if n == 0 or m == 0:
            return np.zeros((m, 1), dtype=np.intp), np.full((m, 1), np.inf)
        bad = self._invalid(pts)
        seen_from = self._off_outline(pts, bad)
        idx, dist = kernels.sight(
            np.ascontiguousarray(seen_from, dtype=np.float64),
            bad,
            self.vertices,
            self._prev,
            self._next,
            *self._obstacle_args(),
        )
        return idx, dist + np.hypot(*(seen_from - pts).T)[:, None]

    def _off_outline(self, pts: np.ndarray, bad: np.ndarray) -> np.ndarray:
        """``pts`` with those on an obstacle's outline (within :data:`ON_OUTLINE`) moved
        out to that distance from it.

        A UAV flying a routed leg flies along a zone's outline (its via-points are the
        outline's vertices): a point on an edge sees no vertex tangentially (both of the
        edge's ends are on its line, on either side by rounding), so a route from there,
        e.g. a replan in flight, would find none. A centimetre out it sees them again.
        """
        out = np.array(pts, dtype=np.float64)
        if self._outline is None or len(out) == 0:
            return out
        rings = self._outline.boundary
        far = shapely.distance(rings, shapely.points(out)) >= ON_OUTLINE
        for i in np.flatnonzero(~far & ~bad):
            p = out[i]
            q = shapely.get_coordinates(shapely.shortest_line(rings, shapely.points(p)))[0]
            inside = shapely.contains_xy(self._outline, p[0], p[1])
            gap = float(np.hypot(*(p - q)))
            if gap > ON_OUTLINE * 1e-3:  # off the line: away from the obstacle
                away = (q - p if inside else p - q) / gap
                candidates = [q + ON_OUTLINE * away]
            else:  # on it: whichever side is free
                angles = np.linspace(0.0, 2 * math.pi, 16, endpoint=False)
                candidates = [q + ON_OUTLINE * np.array([math.cos(t), math.sin(t)]) for t in angles]
            for c in candidates:
                if (
                    not shapely.contains_xy(self._outline, c[0], c[1])
                    and not self._invalid(c[None, :])[0]
                ):
                    out[i] = c
                    break
        return out

    def _solve(
        self, pts: np.ndarray, ia: np.ndarray, ib: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For blocked legs ``pts[ia] -> pts[ib]``: route length and first/last vertex."""
        n = len(self.vertices)
        length = np.full(len(ia), np.inf)
        first = np.full(len(ia), -1, dtype=np.intp)
        last = np.full(len(ia), -1, dtype=np.intp)
        if n == 0 or len(ia) == 0:
            return length, first, last
        idx, dist = self._sight(pts)
        # C[a, v] = min over u seen from a of |a u| + D[u, v] (only the a needed), then
        # for each leg min over v seen from b of C[a, v] + |v b|; the first minimum wins.
        need = np.unique(ia)
        reach, via = kernels.reach(need, idx, dist, self._dist)
        pos = np.searchsorted(need, ia)
        length, last = kernels.finish(pos, ib, idx, dist, reach)
        first = via[pos, last]
        unreachable = ~np.isfinite(length)
        first[unreachable] = -1
        last[unreachable] = -1
        return length, first, last

    # -- public --------------------------------------------------------------------------
    def blocked(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Whether each straight leg ``a[i] -> b[i]`` (shape ``(m, 2)``) is blocked."""
        a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
        b = np.asarray(b, dtype=np.float64).reshape(-1, 2)
        out = _blocked(self._obs, a, b)
        pts = np.vstack([a, b])
        bad = self._invalid(pts)
        return out | bad[: len(a)] | bad[len(a) :]

    def leg_times(
        self,
        a: np.ndarray,
        b: np.ndarray,
        airspeed: float,
        wind: tuple[float, float],
        vertical: flight.Vertical | None = None,
    ) -> np.ndarray:
        """Seconds to fly each leg ``a -> b`` (broadcastable ``(..., 2)`` arrays), routed
        around the airspace when the straight leg is blocked (inf when no route exists);
        each straight segment timed by :func:`flight.segment_times`.
        """
        a = np.asarray(a, dtype=np.float64)
        b = np.asarray(b, dtype=np.float64)
        straight = flight.segment_times(a, b, airspeed, wind, vertical)
        shape = straight.shape
        # Points are made unique before broadcasting (a matrix has n points, n^2 legs).
        pts, inv = np.unique(
            np.vstack([a.reshape(-1, 2), b.reshape(-1, 2)]), axis=0, return_inverse=True
        )
        inv = inv.reshape(-1)
        size_a = a.size // 2
        ia_full = inv[:size_a].reshape(a.shape[:-1])
        ib_full = inv[size_a:].reshape(b.shape[:-1])
        ia_b, ib_b = np.broadcast_arrays(ia_full, ib_full)
        ia, ib = ia_b.reshape(-1), ib_b.reshape(-1)
        # A segment and its reverse are blocked alike: test each unordered pair once.
        lo, hi = np.minimum(ia, ib), np.maximum(ia, ib)
        moving = lo != hi
        code = lo[moving].astype(np.int64) * len(pts) + hi[moving]
        uniq, back = np.unique(code, return_inverse=True)
        ua, ub = np.divmod(uniq, len(pts))
        blocked_pair = _blocked(self._obs, pts[ua], pts[ub])
        bad = self._invalid(pts)
        blocked_pair |= bad[ua] | bad[ub]
        blocked = np.zeros(len(ia), dtype=bool)
        blocked[np.flatnonzero(moving)] = blocked_pair[back.reshape(-1)]
        out = straight.reshape(-1).copy()
        legs = np.flatnonzero(blocked)
        if len(legs):
            out[legs] = self._routed_times(pts, ia[legs], ib[legs], airspeed, wind, vertical)
        return out.reshape(shape)

    def _routed_times(
        self,
        pts: np.ndarray,
        ia: np.ndarray,
        ib: np.ndarray,
        airspeed: float,
        wind: tuple[float, float],
        vertical: flight.Vertical | None,
    ) -> np.ndarray:
        length, first, last = self._solve(pts, ia, ib)
        out = np.full(len(ia), np.inf)
        ok = np.isfinite(length)
        if not np.any(ok):
            return out
        t = self._graph_times(airspeed, wind, vertical)
        u, v = first[ok], last[ok]
        head = flight.segment_times(pts[ia[ok]], self.vertices[u], airspeed, wind, vertical)
        tail = flight.segment_times(self.vertices[v], pts[ib[ok]], airspeed, wind, vertical)
        out[ok] = (head + t[u, v]) + tail
        return out

    def route(self, a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray) -> np.ndarray:
        """Via-points ``(k, 2)`` of the leg ``a -> b``: empty when the straight leg is free.

        Raises
        ------
        InvalidInstanceError
            When no route exists (an end inside a zone or cut off by zones).
        """
        pa = np.asarray(a, dtype=np.float64).reshape(1, 2)
        pb = np.asarray(b, dtype=np.float64).reshape(1, 2)
        if np.array_equal(pa, pb) or not self.blocked(pa, pb)[0]:
            return np.empty((0, 2))
        pts, inv = np.unique(np.vstack([pa, pb]), axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        length, first, last = self._solve(pts, inv[:1], inv[1:])
        if not np.isfinite(length[0]):
            raise InvalidInstanceError(
                f"no route from ({pa[0, 0]:.1f}, {pa[0, 1]:.1f}) to ({pb[0, 0]:.1f}, "
                f"{pb[0, 1]:.1f}) m stays outside the no-fly zones and inside the flight region"
            )
        path = [int(last[0])]
        u = int(first[0])
        while path[-1] != u:
            path.append(int(self._pred[u, path[-1]]))
        return self.vertices[path[::-1]].copy()

    @cached_property
    def size(self) -> tuple[int, int]:
        """``(vertices, edges)`` of the visibility graph."""
        return len(self.vertices), self.edges


def warmup() -> None:
    """Compile (or load from numba's cache) the routing kernels: one routed leg."""
    from shapely.geometry import box

    Router(Airspace.build(box(-10.0, -10.0, 10.0, 10.0), margin=0.0)).leg_times(
        np.array([[-20.0, 0.0]]), np.array([[20.0, 0.0]]), 1.0, (0.0, 0.0)
    )


def flown_path(instance: Any, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The polyline a UAV flies through ``points`` (local metres, in order).

    Returns ``(xy, visit)``: the points with every routed leg's via-points inserted
    (:meth:`Instance.leg_route`), and for each whether it is one of ``points`` (a visit)
    or a via-point (a plain waypoint, not counted as a visit).
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    out, visit = [pts[:1]], [np.ones(min(1, len(pts)), dtype=bool)]
    for a, b in itertools.pairwise(pts):
        via = instance.leg_route(a, b)
        out += [via, b[None, :]]
        visit += [np.zeros(len(via), dtype=bool), np.ones(1, dtype=bool)]
    return np.vstack(out), np.concatenate(visit)
