"""The FastAPI app of the C2 server: REST endpoints, a WebSocket stream, a placeholder page.

Every endpoint under ``/api`` except ``/api/health`` needs the token when the server
has one (``Authorization: Bearer <token>``; the stream also takes ``?token=``).
Errors a client can cause come back as 4xx with ``{"detail": "<one clear line>"}``
and change nothing: 404 unknown mission or UAV, 409 a command that does not fit the
mission's state, 422 a bad request (FastAPI's own 422 for malformed JSON), 400 a
feature this installation lacks.
"""

from __future__ import annotations

import asyncio
import json
import secrets
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Annotated, Any

from fastapi import (
    APIRouter,
    Body,
    Depends,
    FastAPI,
    HTTPException,
    Query,
    Request,
    WebSocket,
    WebSocketDisconnect,
)
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles

import swarmsearch
from swarmsearch.c2.mission import MissionStateError, UnknownUavError
from swarmsearch.c2.service import C2Service, NotAvailableError, UnknownMissionError
from swarmsearch.c2.sightings import incident_routes
from swarmsearch.c2.store import Store
from swarmsearch.c2.tiles import MBTiles, basemap_routes, check_template, tile_routes
from swarmsearch.errors import SwarmSearchError

STATIC = Path(__file__).parent / "static"
#: Seconds between keep-alive pings on an idle stream.
PING_EVERY = 15.0


def demo_request(n_uavs: int) -> dict[str, Any]:
    """The demo mission created when a server starts on an empty database."""
    return {
        "name": "demo: 10 x 10 grid over 1 km, simulated fleet",
        "generator": "grid",
        "rows": 10,
        "cols": 10,
        "width": 1000.0,
        "height": 1000.0,
        "n_uavs": n_uavs,
        "budget_min": 5.0,
        "budget_max": 7.0,
        "planner": "dp",
        "start": True,
    }


def _status(err: SwarmSearchError) -> int:
    if isinstance(err, (UnknownMissionError, UnknownUavError)):
        return 404
    if isinstance(err, MissionStateError):
        return 409
    if isinstance(err, NotAvailableError):
        return 400
    return 422


def create_app(
    db: str = "swarmsearch-c2.db",
    *,
    token: str | None = None,
    speedup: float = 1.0,
    tick: float = 0.1,
    demo_uavs: int = 0,
    run_engine: bool = True,
    basemap: str | None = None,
    tiles: str | None = None,
) -> FastAPI:
    """The C2 app.

    Parameters
    ----------
    db
        SQLAlchemy URL or SQLite file path.
    token
        Required bearer token, or ``None`` for none (only sensible on loopback).
    speedup
        Mission seconds per real second.
    tick
        Real seconds between engine steps (0.1: 10 Hz telemetry and stream).
    demo_uavs
        If positive and the database holds no mission, create and start a demo
        mission with that many simulated UAVs.
    run_engine
        Run the ticker; tests pass ``False`` and call ``app.state.service.tick(dt)``.
    basemap, tiles
        An offline MBTiles file and an online tile URL template for the page
        (:mod:`swarmsearch.c2.tiles`).
    """
    offline = MBTiles(basemap) if basemap else None
    online = check_template(tiles) if tiles else None
    service = C2Service(Store(db), speedup=speedup, tick=tick)
    if demo_uavs > 0 and not service.missions:
        service.create(demo_request(demo_uavs))

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        service.hub.loop = asyncio.get_running_loop()
        task = asyncio.create_task(service.run()) if run_engine else None
        try:
            yield
        finally:
            service.stop()
            if task is not None:
                task.cancel()
                try:
                    await task
                except (asyncio.CancelledError, Exception):
                    pass
            service.store.close()

    app = FastAPI(
        title="swarmsearch C2",
        version=swarmsearch.__version__,
        summary="Fly coordinated search plans on a fleet and replan them in flight.",
        lifespan=lifespan,
    )
    app.state.service = service
    app.state.token = token

    @app.exception_handler(SwarmSearchError)
    async def _user_error(request: Request, err: SwarmSearchError) -> JSONResponse:
        return JSONResponse({"detail": str(err)}, status_code=_status(err))

    def authorize(request: Request) -> None:
        if token is None:
            return
        given = request.headers.get("authorization", "")
        if not secrets.compare_digest(given.encode(), f"Bearer {token}".encode()):
            raise HTTPException(401, "missing or wrong token (Authorization: Bearer <token>)")

    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(STATIC / "index.html")

    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/api/health", tags=["server"])
    def health() -> dict[str, Any]:
        """Liveness: no token needed."""
        return {"ok": True, "version": swarmsearch.__version__, "auth": token is not None}

    api = APIRouter(prefix="/api", dependencies=[Depends(authorize)])
    _add_routes(api, service)
    app.include_router(api)
    app.include_router(tile_routes(offline))
    for extra in (basemap_routes(offline, online), incident_routes(service)):
        app.include_router(extra, dependencies=[Depends(authorize)])
    _add_stream(app, service, token)
    return app


def _add_routes(api: APIRouter, service: C2Service) -> None:
    @api.get("/stats", tags=["server"])
    def stats() -> dict[str, Any]:
        """Ticks, subscribers, stream messages delivered and dropped."""
        return service.stats()

    @api.get("/planners", tags=["server"])
    def planners() -> list[dict[str, Any]]:
        """The registered planners (any name can plan a mission)."""
        return [
            {"name": s.name, "summary": s.summary, "exact": s.exact, "max_nodes": s.max_nodes}
            for s in swarmsearch.available_planners().values()
        ]

    @api.get("/missions", tags=["missions"])
    def list_missions() -> list[dict[str, Any]]:
        """Every mission's live state, oldest first."""
        with service.lock:
            return [e.state_message() for e in service.missions.values()]

    @api.post("/missions", status_code=201, tags=["missions"])
    def create_mission(body: Annotated[dict[str, Any], Body()]) -> dict[str, Any]:
        """Create a mission from ``instance``, ``generator`` or ``geojson`` (see docs/c2.md)."""
        engine = service.create(body)
        with service.lock:
            return engine.state_message()

    @api.get("/missions/{mid}", tags=["missions"])
    def get_mission(mid: str) -> dict[str, Any]:
        """The live state (the same message the stream sends)."""
        with service.lock:
            return service.get(mid).state_message()

    for action in ("start", "pause", "resume", "abort", "rtl"):
        _add_command(api, service, action)

    @api.post("/missions/{mid}/uavs/{uav}/rtl", tags=["commands"])
    def rtl_one(mid: str, uav: int) -> dict[str, Any]:
        """Return one UAV to launch; the others replan."""
        return service.command(mid, "rtl", uav)

    @api.post("/missions/{mid}/replan", tags=["commands"])
    def replan(mid: str) -> dict[str, Any]:
        """Replan a running mission now (reason "operator"); 409 if it is not running."""
        return service.replan(mid, "operator")

    @api.get("/missions/{mid}/export", tags=["missions"])
    def export(
        mid: str, format: str = "qgc", version: Annotated[int | None, Query(ge=1)] = None
    ) -> Response:
        """Mission files (qgc, wpl, kml, geojson, dji) of a plan version as a zip.

        The latest plan by default; 422 when the mission has no geographic frame.
        """
        name, data = service.export(mid, format, version)
        return Response(
            data,
            media_type="application/zip",
            headers={"Content-Disposition": f'attachment; filename="{name}"'},
        )

    @api.post("/missions/{mid}/faults", tags=["simulator"])
    def inject(mid: str, fault: Annotated[dict[str, Any], Body()]) -> dict[str, Any]:
        """Inject a simulator fault: battery_drop, lost, return_early or join."""
        return service.inject(mid, fault)

    @api.get("/missions/{mid}/instance", tags=["missions"])
    def instance(mid: str) -> dict[str, Any]:
        """The mission's instance (with every UAV that joined)."""
        with service.lock:
            return service.get(mid).instance.to_dict()

    @api.get("/missions/{mid}/plans", tags=["history"])
    def plans(mid: str) -> list[dict[str, Any]]:
        """Every plan version with its reason, oldest first."""
        service.get(mid)
        return service.store.plans(mid)

    @api.get("/missions/{mid}/plans/{version}", tags=["history"])
    def plan_version(mid: str, version: int) -> dict[str, Any]:
        service.get(mid)
        found = service.store.plans(mid, version)
        if not found:
            raise HTTPException(404, f"mission {mid} has no plan version {version}")
        return found[0]

    @api.get("/missions/{mid}/visits", tags=["history"])
    def visits(mid: str) -> list[dict[str, Any]]:
        """Visited nodes with mission time and UAV."""
        service.get(mid)
        return service.store.visits(mid)

    @api.get("/missions/{mid}/events", tags=["history"])
    def events(
        mid: str, after: Annotated[int, Query(ge=0)] = 0, limit: Annotated[int, Query(ge=1)] = 1000
    ) -> list[dict[str, Any]]:
        """Events after event id ``after``."""
        service.get(mid)
        return service.store.events(mid, after, min(limit, 10000))

    @api.get("/missions/{mid}/vehicles", tags=["history"])
    def vehicles(mid: str) -> list[dict[str, Any]]:
        """The last saved state of every UAV."""
        service.get(mid)
        return service.store.vehicles(mid)

    @api.get("/missions/{mid}/telemetry", tags=["history"])
    def telemetry(
        mid: str,
        uav: Annotated[int | None, Query(ge=0)] = None,
        after: float = -1.0,
        limit: Annotated[int, Query(ge=1)] = 10000,
    ) -> list[dict[str, Any]]:
        """Downsampled telemetry (one sample per UAV per second of mission time)."""
        engine = service.get(mid)
        if uav is not None:
            engine.track(uav)
        return service.store.telemetry(mid, uav, after, min(limit, 100000))


def _add_command(api: APIRouter, service: C2Service, action: str) -> None:
    def command(mid: str) -> dict[str, Any]:
        return service.command(mid, action)

    what = {
        "start": "Take off and fly the plan.",
        "pause": "Every flying UAV holds position.",
        "resume": "Replan from where everyone is and fly on.",
        "abort": "End the mission: every UAV returns to launch.",
        "rtl": "Return every UAV to launch.",
    }[action]
    command.__doc__ = what
    api.add_api_route(
        f"/missions/{{mid}}/{action}",
        command,
        methods=["POST"],
        tags=["commands"],
        name=action,
        summary=action.upper() if action == "rtl" else action.capitalize(),
    )


def _add_stream(app: FastAPI, service: C2Service, token: str | None) -> None:
    @app.websocket("/api/missions/{mid}/stream")
    async def stream(ws: WebSocket, mid: str) -> None:
        """Live state (about 10 per second) and events of one mission, as JSON texts."""
        if token is not None:
            given = ws.query_params.get("token") or ws.headers.get("authorization", "")
            given = given.removeprefix("Bearer ")
            if not secrets.compare_digest(given.encode(), token.encode()):
                await ws.close(code=1008, reason="missing or wrong token")
                return
        if mid not in service.missions:
            await ws.close(code=1008, reason=f"no mission {mid!r}")
            return
        await ws.accept()
        queue = service.hub.subscribe(mid)
        try:
            first = await asyncio.to_thread(_snapshot, service, mid)
            await ws.send_text(first)
            while True:
                try:
                    text = await asyncio.wait_for(queue.get(), PING_EVERY)
                except TimeoutError:
                    text = json.dumps({"type": "ping", "mission": mid})
                await ws.send_text(text)
                service.hub.delivered += 1
        except (WebSocketDisconnect, RuntimeError, ConnectionError):
            pass
        finally:
            service.hub.unsubscribe(mid, queue)


def _snapshot(service: C2Service, mid: str) -> str:
    with service.lock:
        return json.dumps(service.get(mid).state_message())
