"""Terrain: ground elevations from a DEM (a GeoTIFF in any CRS), kept in the frame.

``swarmsearch area --dem FILE.tif`` samples the elevation model (read with rasterio,
bilinear between cell centres) on a regular grid in the instance's local metres over
the fence's bounding box, and stores that grid in the frame (``frame["terrain"]``), so
a plan file still needs nothing else: every consumer can ask for the ground under any
point, via-points of routed legs included (:meth:`Terrain.ground`).

With a terrain the flight altitude is *above the ground under each waypoint*; missions
stay in the frames the loaders expect (heights relative to the launch point, whose
elevation is recorded): a waypoint's height is ``altitude + ground(p) - ground(launch)``.
Legs are straight between waypoints, so :func:`clearance` reports the legs that pass
closer to the ground than ``--clearance`` metres between their ends.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from swarmsearch.errors import InvalidInstanceError, SwarmSearchError

#: Most grid cells stored in a frame (the cell grows for larger areas).
MAX_CELLS = 40_000
#: Smallest cell in metres.
MIN_CELL = 10.0
#: Plausible elevations (metres above sea level).
ELEVATION_RANGE = (-500.0, 9000.0)


@dataclasses.dataclass(frozen=True, eq=False)
class Terrain:
    """Ground elevations (metres above sea level) on a local grid.

    ``heights[r, c]`` is the ground at ``(x0 + c * cell, y0 + r * cell)``; ``launch``
    the ground at the launch point ``(0, 0)``.
    """

    x0: float
    y0: float
    cell: float
    heights: np.ndarray
    launch: float
    source: str = ""

    def ground(self, xy: np.ndarray) -> np.ndarray:
        """Ground elevation at points ``(m, 2)`` (bilinear; clamped at the grid's edge)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        rows, cols = self.heights.shape
        c = np.clip((xy[:, 0] - self.x0) / self.cell, 0.0, cols - 1.0)
        r = np.clip((xy[:, 1] - self.y0) / self.cell, 0.0, rows - 1.0)
        c0 = np.minimum(np.floor(c).astype(np.intp), cols - 2 if cols > 1 else 0)
        r0 = np.minimum(np.floor(r).astype(np.intp), rows - 2 if rows > 1 else 0)
        c1, r1 = np.minimum(c0 + 1, cols - 1), np.minimum(r0 + 1, rows - 1)
        fc, fr = c - c0, r - r0
        h = self.heights
        top = h[r0, c0] * (1 - fc) + h[r0, c1] * fc
        bottom = h[r1, c0] * (1 - fc) + h[r1, c1] * fc
        return top * (1 - fr) + bottom * fr

    def to_dict(self) -> dict[str, Any]:
        """The JSON form stored as ``frame["terrain"]`` (heights to the centimetre)."""
        return {
            "x0": self.x0,
            "y0": self.y0,
            "cell": self.cell,
            "launch_amsl": self.launch,
            "source": self.source,
            "heights": np.round(self.heights, 2).tolist(),
        }

    @classmethod
    def from_dict(cls, data: Any) -> Terrain:
        """Read and validate :meth:`to_dict`'s form."""
        if not isinstance(data, Mapping):
            raise InvalidInstanceError("frame.terrain: must be an object")
        try:
            x0, y0 = float(data["x0"]), float(data["y0"])
            cell, launch = float(data["cell"]), float(data["launch_amsl"])
            heights = np.asarray(data["heights"], dtype=np.float64)
        except (KeyError, TypeError, ValueError) as err:
            raise InvalidInstanceError(f"frame.terrain: malformed ({err!r})") from None
        lo, hi = ELEVATION_RANGE
        if (
            heights.ndim != 2
            or heights.size == 0
            or heights.size > 4 * MAX_CELLS
            or not all(math.isfinite(v) for v in (x0, y0, cell, launch))
            or not cell > 0
            or not np.all(np.isfinite(heights))
            or heights.min() < lo
            or heights.max() > hi
        ):
            raise InvalidInstanceError("frame.terrain: heights must be a finite 2-D grid")
        return cls(x0, y0, cell, heights, launch, str(data.get("source", "")))


def read_dem(
    path: str | Path,
    to_lonlat: Any,
    bounds: tuple[float, float, float, float],
) -> Terrain:
    """Sample a DEM over ``bounds`` (local metres ``minx, miny, maxx, maxy``).

    ``to_lonlat`` maps local ``(m, 2)`` metres to ``(m, 2)`` lon/lat (the frame's).

    Raises
    ------
    SwarmSearchError
        For an unreadable file, a DEM without a CRS, or one that does not cover the
        bounds (points outside it or on its no-data cells), or implausible heights.
    """
    import pyproj

    try:
        import rasterio
    except ImportError:
        raise SwarmSearchError("--dem needs rasterio: pip install 'swarmsearch[terrain]'") from None

    path = Path(path)
    minx, miny, maxx, maxy = bounds
    cell = max(MIN_CELL, math.sqrt((maxx - minx) * (maxy - miny) / MAX_CELLS))
    cols = math.ceil((maxx - minx) / cell) + 1
    rows = math.ceil((maxy - miny) / cell) + 1
    xs, ys = minx + cell * np.arange(cols), miny + cell * np.arange(rows)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    pts = np.vstack([pts, [[0.0, 0.0]]])  # the launch point last
    try:
        with rasterio.open(path) as ds:
            if ds.crs is None:
                raise SwarmSearchError(
                    f"{path}: the DEM has no coordinate reference system (CRS); "
                    "assign one (e.g. gdal_edit.py -a_srs EPSG:4326) and try again"
                )
            lonlat = to_lonlat(pts)
            to_dem = pyproj.Transformer.from_crs("EPSG:4326", ds.crs.to_wkt(), always_xy=True)
            ex, ey = to_dem.transform(lonlat[:, 0], lonlat[:, 1])
            band = ds.read(1, masked=True).astype(np.float64)
            inv = ~ds.transform  # world -> (col, row), written out (no operator overloads)
            ex, ey = np.asarray(ex), np.asarray(ey)
            col = inv.a * ex + inv.b * ey + inv.c
            row = inv.d * ex + inv.e * ey + inv.f
            heights, ok = _bilinear(band, np.asarray(row) - 0.5, np.asarray(col) - 0.5)
    except rasterio.errors.RasterioIOError as err:
        raise SwarmSearchError(f"{path}: cannot read the DEM: {err}") from None
    if not np.all(ok):
        missing = int(np.count_nonzero(~ok))
        raise SwarmSearchError(
            f"{path}: the DEM does not cover the area, its fence and the launch point "
            f"({missing} of {len(ok)} sample points are outside it or on no-data cells)"
        )
    lo, hi = ELEVATION_RANGE
    if heights.min() < lo or heights.max() > hi:
        raise SwarmSearchError(
            f"{path}: elevations {heights.min():.0f}..{heights.max():.0f} m are not "
            "plausible metres above sea level (wrong units or band?)"
        )
    grid = heights[:-1].reshape(rows, cols)
    return Terrain(float(minx), float(miny), float(cell), grid, float(heights[-1]), path.name)


def _bilinear(
    band: np.ma.MaskedArray, r: np.ndarray, c: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear samples of ``band`` at fractional cell-centre rows/cols, and which are
    valid (inside the raster, no masked corner)."""
    rows, cols = band.shape
    data = np.ma.getdata(band)
    mask = np.ma.getmaskarray(band)
    inside = (r >= -0.5) & (r <= rows - 0.5) & (c >= -0.5) & (c <= cols - 0.5)
    r = np.clip(r, 0.0, rows - 1.0)
    c = np.clip(c, 0.0, cols - 1.0)
    r0 = np.minimum(np.floor(r).astype(np.intp), max(rows - 2, 0))
    c0 = np.minimum(np.floor(c).astype(np.intp), max(cols - 2, 0))
    r1, c1 = np.minimum(r0 + 1, rows - 1), np.minimum(c0 + 1, cols - 1)
    fr, fc = r - r0, c - c0
    corners = [(r0, c0), (r0, c1), (r1, c0), (r1, c1)]
    valid = inside & ~np.any([mask[a, b] for a, b in corners], axis=0)
    valid &= np.all([np.isfinite(data[a, b]) for a, b in corners], axis=0)
    top = data[r0, c0] * (1 - fc) + data[r0, c1] * fc
    bottom = data[r1, c0] * (1 - fc) + data[r1, c1] * fc
    return np.where(valid, top * (1 - fr) + bottom * fr, np.nan), valid


@dataclasses.dataclass(frozen=True)
class LowLeg:
    """A leg of UAV ``uav`` (0-based) between mission points ``a`` and ``b`` that passes
    ``clearance`` metres above the ground at its lowest."""

    uav: int
    a: int
    b: int
    clearance: float


def clearance(
    terrain: Terrain, points: np.ndarray, heights: np.ndarray, uav: int, minimum: float
) -> list[LowLeg]:
    """Legs between consecutive ``points`` (local metres) flown straight from height
    ``heights[i]`` to ``heights[i + 1]`` (metres above sea level) that come closer than
    ``minimum`` metres to the ground (sampled every half cell)."""
    out = []
    for i in range(len(points) - 1):
        p, q = points[i], points[i + 1]
        steps = max(2, math.ceil(np.hypot(*(q - p)) / (terrain.cell / 2)) + 1)
        t = np.linspace(0.0, 1.0, steps)
        line = p + t[:, None] * (q - p)
        above = heights[i] + t * (heights[i + 1] - heights[i]) - terrain.ground(line)
        low = float(above.min())
        if low < minimum:
            out.append(LowLeg(uav, i, i + 1, low))
    return out
