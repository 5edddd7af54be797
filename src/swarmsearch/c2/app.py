"""The FastAPI app of the C2 server: REST endpoints, a WebSocket stream, the page.

Access (see docs/c2.md, "Security"):

* every request's ``Host`` must be in the allow-list (DNS rebinding);
* with tokens, every ``/api`` endpoint except ``/api/health`` needs
  ``Authorization: Bearer <token>``; ``viewer`` tokens read, ``operator`` tokens also
  command; the stream takes the token in its first message (or the header), never in
  the URL;
* without tokens (loopback only), every mutating request needs the same-origin proof
  ``X-Swarmsearch-CSRF: 1`` (a header other sites' pages cannot send) and, when the
  browser sends ``Origin``, our own origin; the stream checks ``Origin`` too;
* failed authentications are limited per client address (429);
* every mutating request is written to the audit log (``GET /api/audit``).

Errors a client can cause come back as 4xx with ``{"detail": "<one clear line>"}`` and
change nothing: 401 no or wrong token, 403 not allowed (role, origin, CSRF proof), 404
unknown mission or UAV, 409 a command that does not fit the mission's state, 413 a
body over the size limit, 422 a bad request, 429 too many failed authentications, 400
a feature this installation lacks or a host not allowed. UAVs count from 1.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import json
import secrets
import time
from collections.abc import AsyncIterator, Awaitable, Callable, MutableMapping
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Annotated, Any

from fastapi import (
    APIRouter,
    Depends,
    FastAPI,
    HTTPException,
    Query,
    Request,
    Security,
    WebSocket,
    WebSocketDisconnect,
)
from fastapi import Path as PathParam
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response
from fastapi.security import APIKeyHeader, HTTPAuthorizationCredentials, HTTPBearer
from fastapi.staticfiles import StaticFiles

import swarmsearch
from swarmsearch.c2.mission import MissionStateError, UnknownUavError
from swarmsearch.c2.schemas import MAX_INT, Error, Fault, MissionRequest, Wind, error_line
from swarmsearch.c2.service import (
    LAG,
    C2Service,
    NotAvailableError,
    UnknownMissionError,
    event_message,
)
from swarmsearch.c2.settings import LOOPBACK_HOSTS, Operator, ServerSettings
from swarmsearch.c2.sightings import incident_routes
from swarmsearch.c2.store import Store
from swarmsearch.c2.tiles import MBTiles, basemap_routes, check_template, tile_routes
from swarmsearch.errors import SwarmSearchError

STATIC = Path(__file__).parent / "static"
#: Seconds between keep-alive pings on an idle stream.
PING_EVERY = 15.0
#: Seconds a stream client has to send its token (first message) when tokens are on.
AUTH_WAIT = 10.0
CSRF_HEADER = "X-Swarmsearch-CSRF"
MUTATING = ("POST", "PUT", "PATCH", "DELETE")
ANONYMOUS = Operator("local", "-" * 8, "operator")
CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data: blob: https: http:; connect-src 'self'; "
    "frame-ancestors 'none'; base-uri 'none'; form-action 'self'"
)
bearer = HTTPBearer(auto_error=False, description="an operator or viewer token")
csrf = APIKeyHeader(
    name=CSRF_HEADER,
    auto_error=False,
    description="same-origin proof for mutating requests when the server has no token",
)
MissionId = Annotated[str, PathParam(max_length=64, description="mission id")]
UavNumber = Annotated[int, PathParam(ge=1, le=MAX_INT, description="UAV number, from 1")]
ERRORS: dict[int | str, dict[str, Any]] = {
    code: {"model": Error, "description": text}
    for code, text in [
        (400, "a feature this installation lacks, or a host that is not allowed"),
        (401, "no token, or a wrong one"),
        (403, "not allowed: viewer token, foreign origin or missing CSRF header"),
        (404, "no such mission, UAV or plan version"),
        (409, "the command does not fit the mission's state"),
        (413, "request body over the server's size limit"),
        (422, "a bad request: the detail names the field"),
        (429, "too many failed authentications from this address: wait"),
    ]
}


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


class AuthLimiter:
    """Failed authentications per client address in a sliding window.

    Hand-written (a dozen lines): rate-limit libraries count every request, and only
    failures must count here, so the operator's own polling is never limited.
    """

    def __init__(self, limit: int, window: float) -> None:
        self.limit, self.window = limit, window
        self.failures: dict[str, collections.deque[float]] = {}

    def blocked(self, client: str) -> float:
        """Seconds until ``client`` may try again (0: now)."""
        seen = self.failures.get(client)
        now = time.monotonic()
        while seen and seen[0] < now - self.window:
            seen.popleft()
        if not seen:
            self.failures.pop(client, None)
            return 0.0
        return seen[0] + self.window - now if len(seen) >= self.limit else 0.0

    def fail(self, client: str) -> None:
        if len(self.failures) > 10_000:  # many addresses: forget the stale ones
            for other in list(self.failures):
                self.blocked(other)
        seen = self.failures.setdefault(client, collections.deque(maxlen=self.limit))
        seen.append(time.monotonic())


def _host_of(value: str) -> str:
    """The host of a ``Host`` header (no port; IPv6 keeps its brackets)."""
    if value.startswith("["):
        return value[: value.find("]") + 1]
    return value.rsplit(":", 1)[0] if value.count(":") == 1 else value


class Guard:
    """Pure ASGI middleware: Host allow-list, body size limit, security headers, audit.

    Hand-written because the body limit must hold for chunked bodies too (read up to
    the limit, refused with 413 before the app parses anything) and the audit needs
    the final status of every command; Starlette has no body-size middleware.
    """

    def __init__(
        self,
        app: Any,
        settings: ServerSettings,
        store: Store,
        methods: Callable[[str], list[str]] | None = None,
    ) -> None:
        self.app, self.settings, self.store = app, settings, store
        self.methods = methods

    def host_allowed(self, scope: MutableMapping[str, Any]) -> bool:
        allowed = self.settings.allowed_hosts
        if "*" in allowed:
            return True
        headers = dict(scope.get("headers") or [])
        host = _host_of(headers.get(b"host", b"").decode("latin-1"))
        return host in allowed

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        if not self.host_allowed(scope):
            if scope["type"] == "websocket":
                await send({"type": "websocket.close", "code": 1008, "reason": "host not allowed"})
                return
            await _plain(send, 400, "host not allowed (see --allow-host)")
            return
        if scope["type"] == "websocket":
            await self.app(scope, receive, send)
            return
        path: str = scope["path"]
        headers = dict(scope.get("headers") or [])
        limit = self.settings.max_body_bytes
        length = headers.get(b"content-length")
        if length is not None and (not length.isdigit() or int(length) > limit):
            await _plain(send, 413, f"request body over {limit} bytes")
            return
        status: dict[str, Any] = {"code": 500, "detail": b""}
        # Read the whole body first (at most the limit), then hand it to the app.
        chunks: list[bytes] = []
        received = 0
        more = scope["method"] not in ("GET", "HEAD", "OPTIONS")
        while more:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            chunk = message.get("body", b"")
            received += len(chunk)
            if received > limit:
                await _plain(send, 413, f"request body over {limit} bytes")
                if scope["method"] in MUTATING and path.startswith("/api/"):
                    await self._audit(scope, path, b"", {"code": 413, "detail": b""})
                return
            chunks.append(chunk)
            more = bool(message.get("more_body", False))
        body = b"".join(chunks)
        replayed = False

        async def replay() -> Any:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        async def send_with_headers(message: Any) -> None:
            if message["type"] == "http.response.start":
                status["code"] = message["status"]
                extra = [
                    (b"x-frame-options", b"DENY"),
                    (b"x-content-type-options", b"nosniff"),
                    (b"referrer-policy", b"no-referrer"),
                    (b"content-security-policy", CSP.encode()),
                ]
                if path.startswith("/api"):
                    extra.append((b"cache-control", b"no-store"))
                headers = list(message.get("headers", []))
                if message["status"] == 405 and self.methods is not None:
                    # Starlette lists the methods of the first route matching the path
                    # only; a path served by several routes (GET and POST) gets them all
                    headers = [(k, v) for k, v in headers if k.lower() != b"allow"]
                    extra.append((b"allow", ", ".join(self.methods(path)).encode()))
                message = {**message, "headers": [*headers, *extra]}
            elif message["type"] == "http.response.body" and len(status["detail"]) < 600:
                status["detail"] += message.get("body", b"")[:600]
            await send(message)

        await self.app(scope, replay, send_with_headers)
        if scope["method"] in MUTATING and path.startswith("/api/"):
            await self._audit(scope, path, body, status)

    async def _audit(self, scope: Any, path: str, body: bytes, status: dict[str, Any]) -> None:
        caller = scope.get("state", {}).get("caller")
        code = int(status["code"])
        result = "ok"
        if code >= 400:
            try:
                result = str(json.loads(status["detail"]).get("detail", ""))[:500]
            except (ValueError, AttributeError):
                result = status["detail"][:200].decode("utf-8", "replace")
        parts = path.split("/")
        entry = {
            "who": caller.name if caller else "-",
            "role": caller.role if caller else "-",
            "client": (scope.get("client") or ("?", 0))[0][:64],
            "method": scope["method"],
            "path": path[:300],
            "mission_id": parts[3][:64] if len(parts) > 3 and parts[2] == "missions" else None,
            "request": body[:2000].decode("utf-8", "replace"),
            "status": code,
            "result": result,
        }
        try:
            await asyncio.to_thread(self.store.audit, **entry)
        except Exception:  # the audit must never turn an answer into a failure
            import logging

            logging.getLogger("swarmsearch").exception("audit log write failed")


async def _plain(send: Callable[[Any], Awaitable[None]], code: int, detail: str) -> None:
    data = json.dumps({"detail": detail}).encode()
    await send(
        {
            "type": "http.response.start",
            "status": code,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(data)).encode()),
                (b"x-frame-options", b"DENY"),
                (b"cache-control", b"no-store"),
            ],
        }
    )
    await send({"type": "http.response.body", "body": data})


def create_app(
    db: str = "swarmsearch-c2.db",
    *,
    token: str | None = None,
    speedup: float = 1.0,
    tick: float = 0.1,
    demo_uavs: int = 0,
    run_engine: bool = True,
    settings: ServerSettings | None = None,
    basemap: str | None = None,
    tiles: str | None = None,
) -> FastAPI:
    """The C2 app.

    Parameters
    ----------
    db
        SQLAlchemy URL or SQLite file path (this app holds its writer lock).
    token
        One operator token named ``operator`` (added to ``settings.operators``), or
        ``None``; with no token at all the API is open to same-origin requests only.
    speedup
        Mission seconds per real second (simulated fleets).
    tick
        Real seconds between engine steps (0.1: 10 Hz telemetry and stream).
    demo_uavs
        If positive and the database holds no mission, create and start a demo
        mission with that many simulated UAVs.
    run_engine
        Run the ticker and plan in the background; tests pass ``False``, call
        ``app.state.service.tick(dt)`` and get every replan at once.
    settings
        Limits and security settings (defaults: :class:`ServerSettings`).
    basemap, tiles
        An offline MBTiles file and an online tile URL template for the page
        (:mod:`swarmsearch.c2.tiles`).
    """
    import dataclasses

    settings = settings or ServerSettings()
    if token is not None:
        ops = (*settings.operators, Operator("operator", token, "operator"))
        settings = dataclasses.replace(settings, operators=ops)
    offline = MBTiles(basemap) if basemap else None
    online = check_template(tiles) if tiles else None
    store = Store(db)
    try:
        service = C2Service(
            store, speedup=speedup, tick=tick, settings=settings, background=run_engine
        )
        if demo_uavs > 0 and not service.missions:
            service.create(demo_request(demo_uavs))
    except BaseException:
        store.close()
        raise

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        service.hub.loop = asyncio.get_running_loop()
        task = asyncio.create_task(service.run()) if run_engine else None
        if run_engine:
            service.warm_up()  # in the background: the server answers meanwhile
        try:
            yield
        finally:
            service.close()
            if task is not None:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await task
            service.store.close()

    app = FastAPI(
        title="swarmsearch C2",
        version=swarmsearch.__version__,
        summary="Fly coordinated search plans on a fleet and replan them in flight.",
        description=__doc__,
        lifespan=lifespan,
        docs_url=None,
        redoc_url=None,
    )
    app.state.service = service
    app.state.token = token
    app.state.settings = settings

    def methods(path: str) -> list[str]:
        found: set[str] = set()
        for route in app.router.routes:
            regex, allowed = getattr(route, "path_regex", None), getattr(route, "methods", None)
            if regex is not None and allowed and regex.match(path):
                found |= set(allowed)
        return sorted(found)

    app.add_middleware(Guard, settings=settings, store=store, methods=methods)
    limiter = AuthLimiter(settings.auth_failures, settings.auth_window)
    app.state.limiter = limiter

    @app.exception_handler(SwarmSearchError)
    async def _user_error(request: Request, err: SwarmSearchError) -> JSONResponse:
        return JSONResponse({"detail": str(err)}, status_code=_status(err))

    @app.exception_handler(RequestValidationError)
    async def _bad_request(request: Request, err: RequestValidationError) -> JSONResponse:
        return JSONResponse({"detail": error_line(list(err.errors()))}, status_code=422)

    def _client(request: Request | WebSocket) -> str:
        return request.client.host if request.client else "?"

    def _origin_ok(conn: Request | WebSocket) -> bool:
        origin = conn.headers.get("origin")
        if origin is None:
            return True  # not a browser (browsers send Origin on cross-origin requests)
        own = {f"{s}://{conn.headers.get('host', '')}" for s in ("http", "https")}
        return origin in own or origin in settings.allowed_origins

    def check_token(given: str, client: str) -> Operator:
        """The operator a token belongs to, or 401 (and a failure counted)."""
        for op in settings.operators:
            if secrets.compare_digest(given.encode(), op.token.encode()):
                return op
        limiter.fail(client)
        raise HTTPException(
            401,
            "missing or wrong token (Authorization: Bearer <token>)",
            headers={"WWW-Authenticate": "Bearer"},
        )

    def authorize(
        request: Request,
        cred: Annotated[HTTPAuthorizationCredentials | None, Security(bearer)],
        proof: Annotated[str | None, Security(csrf)],
    ) -> Operator:
        client = _client(request)
        wait = limiter.blocked(client)
        if wait > 0:
            raise HTTPException(
                429,
                f"too many failed authentications from {client}: wait {wait:.0f} s",
                headers={"Retry-After": str(int(wait) + 1)},
            )
        mutating = request.method in MUTATING
        if not _origin_ok(request):
            raise HTTPException(403, "cross-origin request refused")
        if settings.auth:
            caller = check_token(cred.credentials if cred else "", client)
            if mutating and caller.role != "operator":
                raise HTTPException(403, f"token {caller.name!r} is a viewer: it cannot command")
        else:
            caller = ANONYMOUS
            if mutating and proof != "1":
                raise HTTPException(
                    403, f"mutating requests need the header {CSRF_HEADER}: 1 (same-origin proof)"
                )
        request.state.caller = caller
        return caller

    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(STATIC / "index.html")

    @app.get("/docs", include_in_schema=False)
    def docs() -> HTMLResponse:
        return HTMLResponse(_DOCS_PAGE)

    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/api/health", tags=["server"])
    def health() -> dict[str, Any]:
        """Liveness: no token needed."""
        return {"ok": True, "version": swarmsearch.__version__, "auth": settings.auth}

    api = APIRouter(prefix="/api", dependencies=[Depends(authorize)], responses=ERRORS)
    _add_routes(api, service)
    app.include_router(api)
    app.include_router(tile_routes(offline), responses=ERRORS)
    for extra in (basemap_routes(offline, online), incident_routes(service)):
        app.include_router(extra, dependencies=[Depends(authorize)], responses=ERRORS)
    _add_stream(app, service, settings, check_token, _origin_ok, limiter, _client)
    return app


_DOCS_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>swarmsearch C2 - API</title>
<link rel="icon" href="/static/swagger/favicon-32x32.png">
<link rel="stylesheet" href="/static/swagger/swagger-ui.css"></head>
<body><div id="swagger-ui"></div>
<script src="/static/swagger/swagger-ui-bundle.js"></script>
<script src="/static/swagger/init.js"></script></body></html>
"""


def _public(row: dict[str, Any]) -> dict[str, Any]:
    """A stored row as the API shows it: UAVs counted from 1."""
    if row.get("uav") is not None:
        row = {**row, "uav": row["uav"] + 1}
    return row


def _public_plan(plan: dict[str, Any]) -> dict[str, Any]:
    routes = {str(int(k) + 1): r for k, r in plan["routes"].items()}
    return {**plan, "routes": routes, "home": [k + 1 for k in plan["home"]]}


def _add_routes(api: APIRouter, service: C2Service) -> None:
    @api.get("/stats", tags=["server"])
    def stats() -> dict[str, Any]:
        """Ticks, failures, subscribers, stream messages delivered and dropped."""
        return service.stats()

    @api.get("/planners", tags=["server"])
    def planners() -> list[dict[str, Any]]:
        """The registered planners (any name can plan a mission)."""
        return [
            {"name": s.name, "summary": s.summary, "exact": s.exact, "max_nodes": s.max_nodes}
            for s in swarmsearch.available_planners().values()
        ]

    @api.get("/audit", tags=["server"])
    def audit(
        after: Annotated[int, Query(ge=0, le=MAX_INT)] = 0,
        limit: Annotated[int, Query(ge=1, le=10_000)] = 1000,
        mission: Annotated[str | None, Query(max_length=64)] = None,
    ) -> list[dict[str, Any]]:
        """The audit log: every command (who, when, from where, what, result), oldest first."""
        return service.store.audit_log(after, limit, mission)

    @api.get("/missions", tags=["missions"])
    def list_missions() -> list[dict[str, Any]]:
        """Every mission's live state, oldest first."""
        return service.states()

    @api.post("/missions", status_code=201, tags=["missions"])
    def create_mission(body: MissionRequest) -> dict[str, Any]:
        """Create a mission from ``instance``, ``generator`` or ``geojson`` (see docs/c2.md)."""
        engine = service.create(body)
        return service.state(engine.id)

    @api.get("/missions/{mid}", tags=["missions"])
    def get_mission(mid: MissionId) -> dict[str, Any]:
        """The live state (the same message the stream sends)."""
        return service.state(mid)

    for action in ("start", "pause", "resume", "abort", "rtl"):
        _add_command(api, service, action)

    @api.post("/missions/{mid}/uavs/{uav}/rtl", tags=["commands"])
    def rtl_one(mid: MissionId, uav: UavNumber) -> dict[str, Any]:
        """Return one UAV (numbered from 1) to launch; the others replan."""
        with service.reading(mid) as engine:
            engine.track(uav - 1)
        return service.command(mid, "rtl", uav - 1)

    @api.post("/missions/{mid}/replan", tags=["commands"])
    def replan(mid: MissionId) -> dict[str, Any]:
        """Replan a running mission now (reason "operator"); 409 if it is not running."""
        return service.replan(mid, "operator")

    @api.get("/missions/{mid}/export", tags=["missions"])
    def export(
        mid: MissionId,
        format: Annotated[str, Query(max_length=16)] = "qgc",
        version: Annotated[int | None, Query(ge=1, le=MAX_INT)] = None,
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

    @api.post("/missions/{mid}/wind", tags=["commands"])
    def set_wind(mid: MissionId, body: Wind) -> dict[str, Any]:
        """Plan with this wind from now on (a running mission replans at once); telemetry
        may correct it later. 422 when it is too close to the slowest UAV's airspeed."""
        with service.changing(mid) as engine:
            engine.set_wind(list(body.vector()))
            return engine.state_message()

    @api.post("/missions/{mid}/faults", tags=["simulator"])
    def inject(mid: MissionId, fault: Fault) -> dict[str, Any]:
        """Inject a simulator fault: battery_drop, lost, return_early (a ``uav``) or join."""
        return service.inject(mid, fault)

    @api.get("/missions/{mid}/instance", tags=["missions"])
    def instance(mid: MissionId) -> dict[str, Any]:
        """The mission's instance (with every UAV that joined)."""
        with service.reading(mid) as engine:
            return engine.instance.to_dict()

    @api.get("/missions/{mid}/plans", tags=["history"])
    def plans(mid: MissionId) -> list[dict[str, Any]]:
        """Every plan version with its reason, oldest first (routes keyed by UAV number)."""
        service.get(mid)
        return [_public_plan(p) for p in service.store.plans(mid)]

    @api.get("/missions/{mid}/plans/{version}", tags=["history"])
    def plan_version(
        mid: MissionId, version: Annotated[int, PathParam(ge=1, le=MAX_INT)]
    ) -> dict[str, Any]:
        """One plan version."""
        service.get(mid)
        found = service.store.plans(mid, version)
        if not found:
            raise HTTPException(404, f"mission {mid} has no plan version {version}")
        return _public_plan(found[0])

    @api.get("/missions/{mid}/visits", tags=["history"])
    def visits(mid: MissionId) -> list[dict[str, Any]]:
        """Visited nodes with mission time and UAV."""
        service.get(mid)
        return [_public(v) for v in service.store.visits(mid)]

    @api.get("/missions/{mid}/events", tags=["history"])
    def events(
        mid: MissionId,
        after: Annotated[int, Query(ge=0, le=MAX_INT)] = 0,
        limit: Annotated[int, Query(ge=1, le=10_000)] = 1000,
    ) -> list[dict[str, Any]]:
        """Events after event id ``after`` (``level``: info, warning or critical)."""
        service.get(mid)
        return [_public(e) for e in service.store.events(mid, after, limit)]

    @api.get("/missions/{mid}/vehicles", tags=["history"])
    def vehicles(mid: MissionId) -> list[dict[str, Any]]:
        """The last saved state of every UAV."""
        service.get(mid)
        return [_public(v) for v in service.store.vehicles(mid)]

    @api.get("/missions/{mid}/telemetry", tags=["history"])
    def telemetry(
        mid: MissionId,
        uav: Annotated[int | None, Query(ge=1, le=MAX_INT, description="from 1")] = None,
        after: Annotated[float, Query(ge=-1, le=1e9, allow_inf_nan=False)] = -1.0,
        limit: Annotated[int, Query(ge=1, le=100_000)] = 10000,
    ) -> list[dict[str, Any]]:
        """Downsampled telemetry (one sample per UAV per ``telemetry_every`` s)."""
        with service.reading(mid) as engine:
            if uav is not None:
                engine.track(uav - 1)
        index = None if uav is None else uav - 1
        return [_public(t) for t in service.store.telemetry(mid, index, after, limit)]


def _add_command(api: APIRouter, service: C2Service, action: str) -> None:
    def command(mid: MissionId) -> dict[str, Any]:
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


def _add_stream(
    app: FastAPI,
    service: C2Service,
    settings: ServerSettings,
    check_token: Callable[[str, str], Operator],
    origin_ok: Callable[[WebSocket], bool],
    limiter: AuthLimiter,
    client_of: Callable[[WebSocket], str],
) -> None:
    @app.websocket("/api/missions/{mid}/stream")
    async def stream(
        ws: WebSocket,
        mid: str,
        after: Annotated[int | None, Query(ge=0, le=MAX_INT)] = None,
    ) -> None:
        """Live state (about 10 per second) and events of one mission, as JSON texts.

        With tokens, the first message must be ``{"type": "auth", "token": "..."}``
        (or the request carries ``Authorization: Bearer``). ``after`` (query, or in
        the first message) resumes after that sequence number.
        """
        client = client_of(ws)
        if not origin_ok(ws):
            await ws.close(code=1008, reason="cross-origin stream refused")
            return
        if limiter.blocked(client) > 0:
            await ws.close(code=1008, reason="too many failed authentications: wait")
            return
        if mid not in service.missions:
            await ws.close(code=1008, reason=f"no mission {mid[:64]!r}")
            return
        await ws.accept()
        if settings.auth:
            given = ws.headers.get("authorization", "").removeprefix("Bearer ")
            if not given:
                try:
                    first = json.loads(await asyncio.wait_for(ws.receive_text(), AUTH_WAIT))
                except (TimeoutError, ValueError, WebSocketDisconnect, KeyError):
                    first = {}
                if not isinstance(first, dict):
                    first = {}
                given = str(first.get("token", ""))
                if isinstance(first.get("after"), int) and not isinstance(first["after"], bool):
                    after = first["after"]
            try:
                check_token(given, client)
            except HTTPException:
                await ws.close(code=1008, reason="missing or wrong token")
                return
        sub = service.hub.subscribe(mid)
        hub = service.hub

        async def send(text: str) -> None:
            await asyncio.wait_for(ws.send_text(text), settings.send_timeout)
            hub.delivered += 1

        async def snapshot() -> None:
            state = await asyncio.to_thread(service.state, mid)
            await send(hub.stamp(mid, {**state, "snapshot": True}))

        closed = asyncio.Event()

        async def watch() -> None:  # what the client sends is not used; its close is
            try:
                while (await ws.receive())["type"] != "websocket.disconnect":
                    pass
            except Exception:  # any failure to read: the stream is over (nothing to say)
                pass
            finally:
                closed.set()

        watcher = asyncio.create_task(watch())
        try:
            replay = None if after is None else hub.since(mid, after)
            if replay is None:
                if after is not None:
                    await send(hub.stamp(mid, {"type": "lag", "mission": mid, "missed": None}))
                await snapshot()
            else:
                for text in replay:
                    await send(text)
            while True:
                # the next message, a ping when there is none, or the end: the client gone
                # or the server shutting down (its close reaches ``receive``); without
                # the last, a quiet mission's stream outlived its client by up to a ping,
                # and a shutting-down server waited for it
                getter = asyncio.ensure_future(sub.queue.get())
                ended = asyncio.ensure_future(closed.wait())
                await asyncio.wait(
                    {getter, ended}, timeout=PING_EVERY, return_when="FIRST_COMPLETED"
                )
                ended.cancel()
                if getter.done():
                    text = getter.result()
                else:
                    getter.cancel()
                    if closed.is_set():
                        break
                    text = hub.stamp(mid, {"type": "ping", "mission": mid})
                if closed.is_set():
                    break
                if text == LAG:
                    missed, sub.lagged = sub.lagged, 0
                    hub.lag_notices += 1
                    await send(hub.stamp(mid, {"type": "lag", "mission": mid, "missed": missed}))
                    await snapshot()
                    continue
                await send(text)
        except TimeoutError:  # a send took too long: the client is too slow to follow
            hub.slow_closed += 1
            with contextlib.suppress(Exception):
                await ws.close(code=1013, reason="too slow: reconnect with ?after=<seq>")
        except (WebSocketDisconnect, RuntimeError, ConnectionError):
            pass
        finally:
            watcher.cancel()
            hub.unsubscribe(mid, sub)


__all__ = ["LOOPBACK_HOSTS", "create_app", "demo_request", "event_message"]
