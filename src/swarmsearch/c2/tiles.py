"""Base maps for the C2 page: an offline MBTiles file and an optional online tile URL.

``swarmsearch serve --basemap FILE.mbtiles`` serves the file's tiles at
``/tiles/{z}/{x}/{y}`` (XYZ numbering; MBTiles stores TMS rows, flipped here), read with
the standard library's :mod:`sqlite3` (read-only). ``--tiles URL`` passes an online
XYZ template (``https://.../{z}/{x}/{y}.png``) to the page. ``GET /api/basemap`` tells
the page which of the two it has.

Tiles need no token: the page loads them as ``<img>`` elements, which cannot send an
``Authorization`` header (the same holds for ``/static``).
"""

from __future__ import annotations

import re
import sqlite3
import threading
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException
from fastapi import Path as PathParam
from fastapi.responses import Response

from swarmsearch.errors import SwarmSearchError

#: Highest zoom level served (tile numbers up to 2**MAX_ZOOM - 1).
MAX_ZOOM = 24
_MEDIA = {
    "png": "image/png",
    "jpg": "image/jpeg",
    "jpeg": "image/jpeg",
    "webp": "image/webp",
}
_TEMPLATE = re.compile(r"^https?://[^\s]+$")


class MBTiles:
    """A read-only MBTiles file (raster tiles: png, jpg or webp).

    Parameters
    ----------
    path
        The ``.mbtiles`` file (an SQLite database with ``metadata`` and ``tiles``).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path).expanduser()
        if not self.path.is_file():
            raise SwarmSearchError(f"--basemap: no such file {str(self.path)!r}")
        try:
            self._db = sqlite3.connect(
                f"file:{self.path.resolve()}?mode=ro", uri=True, check_same_thread=False
            )
            meta = dict(self._db.execute("SELECT name, value FROM metadata").fetchall())
            self._db.execute("SELECT 1 FROM tiles LIMIT 1").fetchall()
            zooms = self._db.execute("SELECT MIN(zoom_level), MAX(zoom_level) FROM tiles")
            zmin, zmax = zooms.fetchone()
        except sqlite3.Error as err:
            raise SwarmSearchError(
                f"--basemap: {str(self.path)!r} is not an MBTiles file ({err})"
            ) from None
        fmt = str(meta.get("format", "png")).lower()
        if fmt not in _MEDIA:
            raise SwarmSearchError(
                f"--basemap: tile format {fmt!r} is not supported (raster png, jpg or webp)"
            )
        if zmin is None:
            raise SwarmSearchError(f"--basemap: {str(self.path)!r} holds no tiles")
        self.media_type = _MEDIA[fmt]
        self.name = str(meta.get("name", self.path.stem))
        self.attribution = str(meta.get("attribution", ""))
        self.minzoom, self.maxzoom = int(zmin), int(zmax)
        self.bounds = _bounds(meta.get("bounds"))
        self._lock = threading.Lock()

    def tile(self, z: int, x: int, y: int) -> bytes | None:
        """The tile at XYZ ``(z, x, y)``, or ``None`` if the file does not hold it."""
        row = (1 << z) - 1 - y  # MBTiles rows count from the south (TMS)
        with self._lock:
            found = self._db.execute(
                "SELECT tile_data FROM tiles WHERE zoom_level=? AND tile_column=? AND tile_row=?",
                (z, x, row),
            ).fetchone()
        return None if found is None else bytes(found[0])

    def info(self) -> dict[str, Any]:
        return {
            "url": "/tiles/{z}/{x}/{y}",
            "name": self.name,
            "attribution": self.attribution,
            "minzoom": self.minzoom,
            "maxzoom": self.maxzoom,
            "bounds": self.bounds,
        }

    def close(self) -> None:
        self._db.close()


def _bounds(text: Any) -> list[float] | None:
    """MBTiles ``bounds`` (``"w,s,e,n"``) as four finite numbers in range, else ``None``."""
    try:
        w, s, e, n = (float(v) for v in str(text).split(","))
    except (TypeError, ValueError):
        return None
    if -180 <= w < e <= 180 and -90 <= s < n <= 90:
        return [w, s, e, n]
    return None


def check_template(url: str) -> str:
    """An online tile URL template: http(s) with ``{z}``, ``{x}`` and ``{y}``."""
    if not _TEMPLATE.match(url) or not all(k in url for k in ("{z}", "{x}", "{y}")):
        raise SwarmSearchError(
            f"--tiles: {url!r} is not a tile URL template "
            "(http(s) with {z}, {x} and {y}, e.g. https://tile.openstreetmap.org/{z}/{x}/{y}.png)"
        )
    return url


def tile_routes(basemap: MBTiles | None) -> APIRouter:
    """``/tiles/{z}/{x}/{y}``: the offline base map's tiles (404 without one)."""
    router = APIRouter(tags=["map"])

    @router.get(
        "/tiles/{z}/{x}/{y}",
        response_class=Response,
        responses={
            200: {
                "content": {m: {} for m in sorted(set(_MEDIA.values()))},
                "description": "a tile",
            },
            204: {"description": "the file has no tile there"},
        },
    )
    def tile(
        z: Annotated[int, PathParam(ge=0, le=MAX_ZOOM)],
        x: Annotated[int, PathParam(ge=0)],
        y: Annotated[int, PathParam(ge=0)],
    ) -> Response:
        """One tile of the ``--basemap`` file; 204 where the file has none, 404 without a file."""
        if basemap is None:
            raise HTTPException(404, "this server has no offline base map (serve --basemap)")
        if x >= 1 << z or y >= 1 << z:
            raise HTTPException(404, f"no tile {z}/{x}/{y}: x and y are below 2**z")
        data = basemap.tile(z, x, y)
        if data is None:  # a hole in the file: nothing to draw (204, not an error)
            return Response(status_code=204, headers={"Cache-Control": "max-age=3600"})
        return Response(
            data, media_type=basemap.media_type, headers={"Cache-Control": "max-age=3600"}
        )

    return router


def basemap_routes(basemap: MBTiles | None, online: str | None) -> APIRouter:
    """``GET /api/basemap``: which base maps the page can offer."""
    router = APIRouter(tags=["map"])

    @router.get("/api/basemap")
    def info() -> dict[str, Any]:
        """``offline``: the MBTiles layer (or null); ``online``: the URL template (or null)."""
        return {"offline": None if basemap is None else basemap.info(), "online": online}

    return router
