"""Sightings ("target found here") and alert acknowledgements of the C2 server.

Both are saved in the server's database (their own tables, next to the store's) and
written to the mission's event log (kinds ``sighting`` and ``alert_ack``), so they are
in the history and on the live stream like every other event.

Endpoints (all under ``/api``, with the API's token):

* ``POST /api/missions/{id}/sightings`` ``{lat, lon}`` (geographic missions) or
  ``{x, y}`` (metres east/north of launch), optional ``uav`` (1-based), ``note``,
  ``photo`` (a reference: file name or URL), ``by``; answers the saved sighting.
* ``GET /api/missions/{id}/sightings``: every sighting, oldest first.
* ``GET /api/missions/{id}/sightings/export?format=geojson|kml``: a file of them.
* ``POST /api/missions/{id}/uavs/{uav}/loiter`` ``{x, y}``: send one UAV to hold over
  the waypoint nearest a point (a sighting); the others replan without it.
* ``POST /api/missions/{id}/alerts/ack`` ``{key, who, title}``: who acknowledged which
  alert when (the page's alert keys, e.g. ``lost:2``); ``GET .../alerts/acks`` lists them.
"""

from __future__ import annotations

import json
import math
import time
from typing import Annotated, Any
from xml.sax.saxutils import escape

import numpy as np
from fastapi import APIRouter, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from fastapi.routing import APIRoute
from pydantic import BaseModel, ConfigDict, Field, model_validator
from sqlalchemy import Float, Integer, String, Text, select
from sqlalchemy.orm import DeclarativeBase, Mapped, Session, mapped_column

from swarmsearch.c2.mission import MissionEngine, UnknownUavError
from swarmsearch.c2.service import C2Service
from swarmsearch.errors import SwarmSearchError

#: Largest |x| or |y| of a sighting in metres from launch.
MAX_OFFSET = 1.0e6
_TEXT = 1000


class _Base(DeclarativeBase):
    pass


class SightingRow(_Base):
    __tablename__ = "sightings"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    mission_id: Mapped[str] = mapped_column(String(64), index=True)
    clock: Mapped[float] = mapped_column(Float)
    created_at: Mapped[float] = mapped_column(Float)
    x: Mapped[float] = mapped_column(Float)
    y: Mapped[float] = mapped_column(Float)
    lat: Mapped[float | None] = mapped_column(Float, nullable=True)
    lon: Mapped[float | None] = mapped_column(Float, nullable=True)
    uav: Mapped[int | None] = mapped_column(Integer, nullable=True)  # 1-based
    note: Mapped[str] = mapped_column(Text)
    photo: Mapped[str] = mapped_column(Text)
    by: Mapped[str] = mapped_column(String(100))


class AlertAckRow(_Base):
    __tablename__ = "alert_acks"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    mission_id: Mapped[str] = mapped_column(String(64), index=True)
    key: Mapped[str] = mapped_column(String(200))
    title: Mapped[str] = mapped_column(Text)
    who: Mapped[str] = mapped_column(String(100))
    at: Mapped[float] = mapped_column(Float)
    clock: Mapped[float] = mapped_column(Float)


class SightingIn(BaseModel):
    """A sighting as posted: a position (lat/lon or x/y), what saw it and a note."""

    model_config = ConfigDict(extra="forbid")

    lat: Annotated[float, Field(ge=-90, le=90, allow_inf_nan=False)] | None = None
    lon: Annotated[float, Field(ge=-180, le=180, allow_inf_nan=False)] | None = None
    x: Annotated[float, Field(ge=-MAX_OFFSET, le=MAX_OFFSET, allow_inf_nan=False)] | None = None
    y: Annotated[float, Field(ge=-MAX_OFFSET, le=MAX_OFFSET, allow_inf_nan=False)] | None = None
    uav: Annotated[int, Field(ge=1)] | None = None
    note: Annotated[str, Field(max_length=_TEXT)] = ""
    photo: Annotated[str, Field(max_length=_TEXT)] = ""
    by: Annotated[str, Field(max_length=100)] = ""

    @model_validator(mode="after")
    def _one_position(self) -> SightingIn:
        geo = self.lat is not None or self.lon is not None
        local = self.x is not None or self.y is not None
        if geo == local:
            raise ValueError("give the position as lat and lon, or as x and y (metres)")
        if geo and (self.lat is None or self.lon is None):
            raise ValueError("give both lat and lon")
        if local and (self.x is None or self.y is None):
            raise ValueError("give both x and y")
        return self


class LoiterIn(BaseModel):
    """Where to hold: metres east/north of launch (the page sends a sighting's x, y)."""

    model_config = ConfigDict(extra="forbid")

    x: Annotated[float, Field(ge=-MAX_OFFSET, le=MAX_OFFSET, allow_inf_nan=False)]
    y: Annotated[float, Field(ge=-MAX_OFFSET, le=MAX_OFFSET, allow_inf_nan=False)]


class AckIn(BaseModel):
    """An acknowledgement: which alert (the page's key), who, and its title."""

    model_config = ConfigDict(extra="forbid")

    key: Annotated[str, Field(min_length=1, max_length=200)]
    who: Annotated[str, Field(min_length=1, max_length=100)]
    title: Annotated[str, Field(max_length=300)] = ""


class _OneLineErrors(APIRoute):
    """422 with one line naming the field, never echoing the input.

    FastAPI's own 422 echoes the input, which fails to encode for NaN or infinity
    (a 500 instead of a 422).
    """

    def get_route_handler(self) -> Any:
        handler = super().get_route_handler()

        async def route(request: Request) -> Response:
            try:
                return await handler(request)
            except RequestValidationError as err:
                parts = []
                for e in err.errors():
                    loc = ".".join(str(p) for p in e.get("loc", ()) if p != "body")
                    parts.append(f"{loc}: {e.get('msg', 'invalid')}" if loc else e.get("msg", ""))
                return JSONResponse({"detail": "; ".join(parts)}, status_code=422)

        return route


def _row(row: _Base) -> dict[str, Any]:
    return {c.key: getattr(row, c.key) for c in row.__table__.columns if c.key != "mission_id"}


def _locate(
    engine: MissionEngine, body: SightingIn
) -> tuple[float, float, float | None, float | None]:
    """``(x, y, lat, lon)`` of a sighting; lat/lon only for geographic missions."""
    frame = None
    if engine.instance.frame is not None:
        from swarmsearch.geo import frame_of  # needs pyproj, present with a frame

        frame = frame_of(engine.instance)
    if body.lat is not None and body.lon is not None:
        if frame is None:
            raise SwarmSearchError(
                "this mission has no geographic frame: give the sighting as x, y (metres)"
            )
        x, y = (float(v) for v in frame.from_lonlat(np.array([[body.lon, body.lat]]))[0])
        if not (math.isfinite(x) and math.isfinite(y)) or max(abs(x), abs(y)) > MAX_OFFSET:
            raise SwarmSearchError("the sighting is more than 1000 km from launch")
        return x, y, float(body.lat), float(body.lon)
    assert body.x is not None and body.y is not None
    if frame is None:
        return float(body.x), float(body.y), None, None
    lon, lat = (float(v) for v in frame.to_lonlat(np.array([[body.x, body.y]]))[0])
    return float(body.x), float(body.y), lat, lon


def _where(s: dict[str, Any]) -> str:
    if s["lat"] is not None:
        return f"{s['lat']:.6f}, {s['lon']:.6f}"
    return f"{s['x']:.0f} m E, {s['y']:.0f} m N"


def to_geojson(mid: str, sightings: list[dict[str, Any]]) -> dict[str, Any]:
    """Sightings as a GeoJSON FeatureCollection (geographic ones only: [lon, lat])."""
    feats = [
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": [s["lon"], s["lat"]]},
            "properties": {k: v for k, v in s.items() if k not in ("lat", "lon")}
            | {"mission": mid},
        }
        for s in sightings
        if s["lat"] is not None
    ]
    return {"type": "FeatureCollection", "features": feats}


def to_kml(mid: str, sightings: list[dict[str, Any]]) -> str:
    """Sightings as KML placemarks (geographic ones only)."""
    marks = []
    for s in sightings:
        if s["lat"] is None:
            continue
        when = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(s["created_at"]))
        uav = f"UAV {s['uav']}" if s["uav"] else "operator"
        desc = f"{uav}, mission time {s['clock']:.0f} s. {s['note']}"
        if s["photo"]:
            desc += f" Photo: {s['photo']}"
        marks.append(
            "<Placemark>"
            f"<name>Sighting {s['id']}</name>"
            f"<description>{escape(desc)}</description>"
            f"<TimeStamp><when>{when}</when></TimeStamp>"
            f"<Point><coordinates>{s['lon']:.8f},{s['lat']:.8f},0</coordinates></Point>"
            "</Placemark>"
        )
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<kml xmlns="http://www.opengis.net/kml/2.2"><Document>'
        f"<name>swarmsearch mission {escape(mid)} sightings</name>"
        + "".join(marks)
        + "</Document></kml>\n"
    )


def incident_routes(service: C2Service) -> APIRouter:
    """The sighting and alert-acknowledgement endpoints (mount under the API's auth)."""
    _Base.metadata.create_all(service.store.engine)
    db = service.store.engine
    router = APIRouter(prefix="/api/missions/{mid}", route_class=_OneLineErrors)

    def _list(mid: str) -> list[dict[str, Any]]:
        with Session(db) as s:
            q = select(SightingRow).where(SightingRow.mission_id == mid).order_by(SightingRow.id)
            return [_row(r) for r in s.scalars(q)]

    @router.post("/sightings", status_code=201, tags=["sightings"])
    def add_sighting(mid: str, body: SightingIn) -> dict[str, Any]:
        """Record a sighting (saved, and in the event log as ``sighting``)."""
        with service.changing(mid) as engine:
            if body.uav is not None and body.uav > len(engine.tracks):
                raise UnknownUavError(f"unknown UAV {body.uav} (UAVs 1..{len(engine.tracks)})")
            x, y, lat, lon = _locate(engine, body)
            row = SightingRow(
                mission_id=mid,
                clock=engine.clock,
                created_at=time.time(),
                x=x,
                y=y,
                lat=lat,
                lon=lon,
                uav=body.uav,
                note=body.note.strip(),
                photo=body.photo.strip(),
                by=body.by.strip(),
            )
            with Session(db) as s, s.begin():
                s.add(row)
                s.flush()
                out = _row(row)
            who = f"UAV {body.uav}" if body.uav else (out["by"] or "operator")
            note = f": {out['note']}" if out["note"] else ""
            uav0 = None if body.uav is None else body.uav - 1
            # the engine's event log is the mission's history: saved and streamed with it
            engine._event("sighting", uav0, f"TARGET sighted at {_where(out)} by {who}{note}")
        return out

    @router.get("/sightings", tags=["sightings"])
    def sightings(mid: str) -> list[dict[str, Any]]:
        """Every sighting of the mission, oldest first."""
        service.get(mid)
        return _list(mid)

    @router.get(
        "/sightings/export",
        tags=["sightings"],
        response_class=Response,
        responses={
            200: {
                "content": {"application/geo+json": {}, "application/vnd.google-earth.kml+xml": {}},
                "description": "the sightings as a GeoJSON or KML file",
            }
        },
    )
    def export(
        mid: str, format: Annotated[str, Query(pattern="^(geojson|kml)$")] = "geojson"
    ) -> Response:
        """The sightings as GeoJSON or KML (geographic missions: lat/lon points)."""
        service.get(mid)
        found = _list(mid)
        if format == "kml":
            data, media = to_kml(mid, found), "application/vnd.google-earth.kml+xml"
        else:
            data, media = json.dumps(to_geojson(mid, found)), "application/geo+json"
        name = f"mission-{mid}-sightings.{format}"
        return Response(
            data,
            media_type=media,
            headers={"Content-Disposition": f'attachment; filename="{name}"'},
        )

    @router.post("/uavs/{uav}/loiter", tags=["commands"])
    def loiter(mid: str, uav: int, body: LoiterIn) -> dict[str, Any]:
        """Send one UAV to hold over the waypoint nearest ``(x, y)``; the others replan.

        ``uav`` counts from 1, as the other mission commands do. 409 unless the mission
        runs (or is paused) and the UAV flies.
        """
        with service.changing(mid) as engine:
            engine.track(uav - 1)
            engine.loiter(uav - 1, body.x, body.y)
            return engine.state_message()

    @router.post("/alerts/ack", status_code=201, tags=["alerts"])
    def acknowledge(mid: str, body: AckIn) -> dict[str, Any]:
        """Record who acknowledged an alert, and when (in the event log as ``alert_ack``)."""
        with service.changing(mid) as engine:
            row = AlertAckRow(
                mission_id=mid,
                key=body.key,
                title=body.title.strip(),
                who=body.who.strip(),
                at=time.time(),
                clock=engine.clock,
            )
            if not row.who:
                raise SwarmSearchError("who: give the name of the person acknowledging")
            with Session(db) as s, s.begin():
                s.add(row)
                s.flush()
                out = _row(row)
            engine._event(
                "alert_ack", None, f"alert acknowledged by {out['who']}: {out['title'] or body.key}"
            )
        return out

    @router.get("/alerts/acks", tags=["alerts"])
    def acks(mid: str) -> list[dict[str, Any]]:
        """Every acknowledgement of the mission, oldest first."""
        service.get(mid)
        with Session(db) as s:
            q = select(AlertAckRow).where(AlertAckRow.mission_id == mid).order_by(AlertAckRow.id)
            return [_row(r) for r in s.scalars(q)]

    return router
