"""Issue 15: the C2 server for the field — validation at the edge, fail loud, no stall,
one writer, a stream that says when it is late, locked down. One test per defect found
by probing the old server (each failed there); in-process (TestClient) unless a real
process is the point (two servers, TLS).
"""

from __future__ import annotations

import asyncio
import dataclasses
import json
import shutil
import ssl
import subprocess
import sys
import threading
import warnings
from typing import Any

import httpx
import pytest

from c2support import (
    CSRF,
    GRID,
    free_port,
    local_client,
    two_servers_refused,
    wait_for,
)
from c2support import SQUARE_AREA as AREA

pytest.importorskip("fastapi")
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from swarmsearch.c2 import service as service_module
from swarmsearch.c2.app import create_app
from swarmsearch.c2.service import Hub
from swarmsearch.c2.settings import Operator, ServerSettings
from swarmsearch.c2.store import DatabaseInUseError, Store

WORLD = {
    "type": "Polygon",
    "coordinates": [[[-180, -85], [180, -85], [180, 85], [-180, 85], [-180, -85]]],
}


def _raw(client: Any, path: str, text: str) -> Any:
    """POST a JSON text as is (NaN and Infinity are JSON extensions Python parses)."""
    return client.post(path, content=text, headers={"content-type": "application/json"})


def _mission(client: Any, **body: Any) -> str:
    r = client.post("/api/missions", json={**GRID, "start": True, **body})
    assert r.status_code == 201, r.text
    return str(r.json()["mission"])


# -- 1. validation at the edge --------------------------------------------------------------------
@pytest.mark.parametrize(
    ("extra", "field"),
    [
        ('"lost_after": NaN', "lost_after"),
        ('"telemetry_every": NaN', "telemetry_every"),
        ('"replan_every": Infinity', "replan_every"),
        ('"replan_time_limit": 1e9', "replan_time_limit"),
        ('"seed": -1', "seed"),
        ('"budget_max": Infinity', "budget_max"),
        ('"n_uavs": 2000', "n_uavs"),
        ('"reserve": NaN', "reserve"),
        ('"name": "' + "x" * 500 + '"', "name"),
    ],
)
def test_bad_numbers_are_refused_before_anything_runs(client, extra, field):
    body = json.dumps(GRID)[:-1] + ", " + extra + "}"
    r = _raw(client, "/api/missions", body)
    assert r.status_code == 422 and field in r.json()["detail"], r.text
    assert client.get("/api/missions").json() == []


def test_fleet_size_is_capped_by_the_settings(tmp_path):
    settings = ServerSettings(max_uavs=4, max_nodes=30)
    app = create_app(str(tmp_path / "cap.db"), run_engine=False, settings=settings)
    with local_client(app) as c:
        r = c.post("/api/missions", json={**GRID, "rows": 5, "cols": 5, "n_uavs": 5})
        assert r.status_code == 422 and "the server takes 4" in r.json()["detail"]
        r = c.post("/api/missions", json=GRID)  # 36 nodes
        assert r.status_code == 422 and "the server takes 30" in r.json()["detail"]
        mid = _mission(c, rows=5, cols=5, n_uavs=4)
        r = c.post(f"/api/missions/{mid}/faults", json={"kind": "join", "budget": 300})
        assert r.status_code == 422 and "the server takes 4" in r.json()["detail"]


def test_nan_join_budget_is_refused_and_the_mission_keeps_flying(client, app):
    mid = _mission(client)
    r = _raw(client, f"/api/missions/{mid}/faults", '{"kind": "join", "budget": NaN}')
    assert r.status_code == 422 and "budget" in r.json()["detail"]
    for _ in range(5):
        app.state.service.tick(1.0)
    state = client.get(f"/api/missions/{mid}").json()
    assert state["clock"] == 5 and not state["degraded"] and len(state["uavs"]) == 3


@pytest.mark.parametrize(
    "path",
    [
        "/api/missions/{mid}/events?after=9223372036854775808",
        "/api/missions/{mid}/events?limit=9223372036854775808",
        "/api/missions/{mid}/telemetry?uav=9223372036854775808",
        "/api/missions/{mid}/telemetry?after=NaN",
        "/api/missions/{mid}/plans/9223372036854775808",
        "/api/missions/{mid}/export?version=9223372036854775808",
        "/api/audit?after=9223372036854775808",
    ],
)
def test_huge_query_integers_are_422_not_500(client, path):
    mid = _mission(client)
    r = client.get(path.format(mid=mid))
    assert r.status_code == 422, r.text


def test_nan_launch_and_bad_geojson_numbers_are_422(client):
    body = {"geojson": AREA, "launch": [47.37, 8.54], "budgets": [600], "spacing": 150}
    text = json.dumps(body).replace("[47.37, 8.54]", "[NaN, 8.54]")
    r = _raw(client, "/api/missions", text)
    assert r.status_code == 422 and "launch" in r.json()["detail"]
    r = _raw(client, "/api/missions", json.dumps(body).replace("[600]", "[Infinity]"))
    assert r.status_code == 422 and "budgets" in r.json()["detail"]
    r = client.post("/api/missions", json={**body, "spacing": 0.01})
    assert r.status_code == 422 and "spacing" in r.json()["detail"]


def test_a_whole_world_area_at_1_m_is_refused_without_building_a_grid(client, monkeypatch):
    pytest.importorskip("pyproj")
    geo = pytest.importorskip("swarmsearch.geo")

    def never(*args: Any, **kw: Any) -> Any:
        raise AssertionError("the grid was built (or counted) before the size was refused")

    monkeypatch.setattr(geo, "area_instance", never)
    body = {"geojson": WORLD, "launch": [47.37, 8.54], "budgets": [600], "spacing": 1}
    r = client.post("/api/missions", json=body)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert "waypoints" in detail and "use a spacing of at least" in detail


def test_bodies_over_the_size_limit_are_413(client):
    big = {**GRID, "name": "x", "pad": "y" * 2_100_000}
    r = client.post("/api/missions", json=big)
    assert r.status_code == 413 and "over 2000000 bytes" in r.json()["detail"]

    def chunks() -> Any:  # no Content-Length: counted as it arrives
        for _ in range(30):
            yield b" " * 100_000

    r = client.post("/api/missions", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413
    assert client.get("/api/missions").json() == []


def test_openapi_documents_bodies_auth_and_every_error(client):
    schema = client.get("/openapi.json").json()
    schemes = schema["components"]["securitySchemes"]
    assert schemes["HTTPBearer"]["scheme"] == "bearer"
    assert schemes["APIKeyHeader"]["name"] == "X-Swarmsearch-CSRF"
    create = schema["paths"]["/api/missions"]["post"]
    ref = create["requestBody"]["content"]["application/json"]["schema"]["$ref"]
    body = schema["components"]["schemas"][ref.rsplit("/", 1)[1]]
    assert body["properties"]["lost_after"]["maximum"] == 3600
    for path, op in [("/api/missions/{mid}/pause", "post"), ("/api/missions/{mid}", "get")]:
        codes = set(schema["paths"][path][op]["responses"])
        assert {"401", "403", "404", "409", "413", "422", "429"} <= codes
    fault = schema["paths"]["/api/missions/{mid}/faults"]["post"]["requestBody"]
    assert "$ref" in fault["content"]["application/json"]["schema"]


# -- 2. fail loud ---------------------------------------------------------------------------------
@pytest.mark.parametrize("action", ["hold", "rtl"])
def test_a_failing_step_degrades_alarms_retries_then_commands_the_safe_action(tmp_path, action):
    settings = ServerSettings(fail_limit=3, safe_action=action)
    app = create_app(str(tmp_path / "f.db"), run_engine=False, settings=settings)
    with local_client(app) as c:
        mid = _mission(c)
        service = app.state.service
        for _ in range(10):
            service.tick(1.0)
        engine = service.get(mid)
        fleet = engine.fleet
        real_advance = fleet.advance
        calls = []

        def broken(dt: float) -> Any:
            calls.append(dt)
            raise RuntimeError("telemetry link down")

        fleet.advance = broken
        with c.websocket_connect(f"ws://localhost/api/missions/{mid}/stream") as ws:
            ws.receive_json()  # the snapshot
            service.tick(1.0)
            msgs = [ws.receive_json() for _ in range(2)]
        assert msgs[0]["type"] == "event" and msgs[0]["kind"] == "step_failed"
        assert msgs[0]["level"] == "critical" and "telemetry link down" in msgs[0]["message"]
        assert msgs[1]["degraded"] is True and msgs[1]["failures"] == 1
        state = c.get(f"/api/missions/{mid}").json()
        assert state["degraded"] and "telemetry link down" in state["last_error"]
        service.tick(1.0)
        assert len(calls) == 2  # retried on every tick
        service.tick(1.0)  # the third failure in a row
        kinds = [(e["kind"], e["level"]) for e in c.get(f"/api/missions/{mid}/events").json()]
        assert ("step_failed", "critical") in kinds and ("safe_action", "critical") in kinds
        modes = {v.mode for v in fleet.vehicles}
        assert modes <= ({"hold", "landed"} if action == "hold" else {"rtl", "landed"})
        state = c.get(f"/api/missions/{mid}").json()
        assert state["state"] == ("paused" if action == "hold" else "aborted")
        fleet.advance = real_advance
        service.tick(1.0)
        state = c.get(f"/api/missions/{mid}").json()
        assert not state["degraded"] and state["failures"] == 0
        assert "recovered" in [e["kind"] for e in c.get(f"/api/missions/{mid}/events").json()]
        assert c.get("/api/stats").json()["failed_steps"] == 3


def test_a_failing_save_degrades_the_mission_visibly(client, app, monkeypatch):
    mid = _mission(client)
    service = app.state.service

    def broken(*args: Any, **kw: Any) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(service.store, "save", broken)
    service.tick(1.0)
    assert client.get(f"/api/missions/{mid}").json()["degraded"]
    monkeypatch.undo()
    service.tick(1.0)
    events = client.get(f"/api/missions/{mid}/events").json()
    failed = [e for e in events if e["kind"] == "step_failed"]
    assert failed and "disk full" in failed[0]["message"] and failed[0]["level"] == "critical"


# -- 3. concurrency -------------------------------------------------------------------------------
def test_planning_runs_outside_every_lock_and_a_stale_plan_is_replanned(tmp_path, monkeypatch):
    """Mission B's replan blocks in the planner; A ticks, reads and commands meanwhile."""
    settings = ServerSettings(plan_in="thread")  # the patched planner runs in this process
    app = create_app(str(tmp_path / "c.db"), run_engine=False, settings=settings)
    service = app.state.service
    service.background = True  # but planning in worker threads, as in a running server
    gate, inside = threading.Event(), threading.Event()
    real = service_module.compute_replan
    blocked: set[str] = set()

    def slow(job: Any, *args: Any) -> Any:
        if job.reason.startswith("operator") or "lost" in job.reason:
            inside.set()
            assert gate.wait(30), "the test never opened the gate"
        return real(job, *args)

    monkeypatch.setattr(service_module, "compute_replan", slow)
    with local_client(app) as c:
        a = _mission(c, name="A", budget_min=6, budget_max=6)
        b = _mission(c, name="B", budget_min=6, budget_max=6)
        for _ in range(5):
            service.tick(1.0)
        replan = threading.Thread(
            target=lambda: blocked.add(c.post(f"/api/missions/{b}/replan").text)
        )
        replan.start()
        assert inside.wait(30)
        for _ in range(5):
            service.tick(1.0)  # neither the ticker nor A waits for B's planner
        assert c.get(f"/api/missions/{a}").json()["clock"] == 10
        assert c.post(f"/api/missions/{a}/pause").json()["state"] == "paused"
        state_b = c.get(f"/api/missions/{b}").json()
        assert state_b["clock"] == 10 and state_b["replanning"]  # B flies on meanwhile
        version = state_b["plan_version"]
        # something changes under the plan: it is thrown away and made again
        c.post(f"/api/missions/{b}/faults", json={"kind": "lost", "uav": 1})
        for _ in range(7):
            service.tick(1.0)
        gate.set()
        replan.join(30)
        wait_for(lambda: not c.get(f"/api/missions/{b}").json()["replanning"], 30, "B's plan")
        plans = c.get(f"/api/missions/{b}/plans").json()
        assert plans[-1]["version"] > version
        assert "operator" not in [p["reason"] for p in plans]  # the stale one was not flown
        assert any("UAV 1 lost" in p["reason"] and "operator" in p["reason"] for p in plans)


def test_real_fleets_follow_the_wall_clock(tmp_path):
    app = create_app(str(tmp_path / "w.db"), run_engine=False, speedup=50)
    service = app.state.service
    service.background = True  # as in a running server (hand-stepped tests keep dt as given)
    with local_client(app) as c:
        sim, real = _mission(c), _mission(c)
        service.get(real).fleet.kind = "mavlink-like"  # any fleet that is not a simulator
        service.tick(5.0)
        service.tick(5.0)
        assert c.get(f"/api/missions/{sim}").json()["clock"] == 10
        assert c.get(f"/api/missions/{real}").json()["clock"] < 5  # real seconds, not 10


# -- 4. one writer --------------------------------------------------------------------------------
def test_one_store_per_database(tmp_path):
    db = str(tmp_path / "one.db")
    first = Store(db)
    with pytest.raises(DatabaseInUseError, match="in use by another swarmsearch serve"):
        Store(db)
    first.close()
    Store(db).close()  # released


def test_a_second_server_on_the_same_database_refuses_to_start(tmp_path):
    line = two_servers_refused(tmp_path / "shared.db", tmp_path)
    assert "in use by another swarmsearch serve" in line and "shared.db.lock" in line


# -- 5. stream ------------------------------------------------------------------------------------
def test_stream_messages_are_numbered_and_a_client_resumes(client, app):
    mid = _mission(client)
    tick = app.state.service.tick
    url = f"ws://localhost/api/missions/{mid}/stream"
    with client.websocket_connect(url) as ws:
        first = ws.receive_json()
        assert first["snapshot"] and first["ts"] > 0
        tick(1.0)
        got = [ws.receive_json() for _ in range(1)]
    last = got[-1]["seq"]
    assert last == first["seq"] + 1
    for _ in range(3):
        tick(1.0)
    with client.websocket_connect(f"{url}?after={last}") as ws:
        resumed = [ws.receive_json() for _ in range(3)]
    assert [m["seq"] for m in resumed] == [last + 1, last + 2, last + 3]
    assert [m["clock"] for m in resumed] == [2, 3, 4] and not any("snapshot" in m for m in resumed)
    with client.websocket_connect(f"{url}?after=999999") as ws:  # unknown: start afresh
        lag, snap = ws.receive_json(), ws.receive_json()
    assert lag["type"] == "lag" and snap["snapshot"] and snap["clock"] == 4


def test_a_slow_client_gets_a_lag_notice_and_drops_are_counted():
    async def run() -> tuple[list[str], Hub]:
        hub = Hub(maxsize=4)
        sub = hub.subscribe("m")
        for i in range(6):
            hub.publish("m", {"type": "state", "i": i})
        await asyncio.sleep(0.01)  # let the fan-out callbacks run
        out = []
        while not sub.queue.empty():
            out.append(sub.queue.get_nowait())
        return out, hub

    queued, hub = asyncio.run(run())
    assert queued[0] == service_module.LAG  # first the notice, then only what is new
    assert [json.loads(t)["i"] for t in queued[1:]] == [5]  # 0..4 missed: never sent late
    assert hub.dropped == 5
    assert [json.loads(t)["seq"] for t in hub.since("m", 3) or []] == [4, 5, 6]


# -- 6. security ----------------------------------------------------------------------------------
def test_no_token_mode_needs_a_same_origin_proof_for_commands(app):
    with TestClient(app, base_url="http://localhost") as c:  # no CSRF header
        r = c.post("/api/missions", json=GRID)
        assert r.status_code == 403 and "X-Swarmsearch-CSRF" in r.json()["detail"]
        assert c.get("/api/missions").status_code == 200  # reading needs nothing
        ok = c.post("/api/missions", json=GRID, headers=CSRF)
        assert ok.status_code == 201
        evil = {**CSRF, "Origin": "https://evil.example"}
        mid = ok.json()["mission"]
        r = c.post(f"/api/missions/{mid}/start", headers=evil)
        assert r.status_code == 403 and "cross-origin" in r.json()["detail"]
        same = {**CSRF, "Origin": "http://localhost"}
        assert c.post(f"/api/missions/{mid}/start", headers=same).status_code == 200


def test_stream_origin_and_host_are_checked(client):
    mid = _mission(client)
    url = f"ws://localhost/api/missions/{mid}/stream"
    with (
        pytest.raises(WebSocketDisconnect),
        client.websocket_connect(url, headers={"Origin": "https://evil.example"}) as ws,
    ):
        ws.receive_json()
    with client.websocket_connect(url, headers={"Origin": "http://localhost"}) as ws:
        assert ws.receive_json()["mission"] == mid
    r = client.get("/api/missions", headers={"Host": "attacker.example"})
    assert r.status_code == 400 and "host not allowed" in r.json()["detail"]
    assert client.get("/api/missions", headers={"Host": "127.0.0.1:8000"}).status_code == 200


def test_security_headers(client):
    page = client.get("/")
    assert page.headers["x-frame-options"] == "DENY"
    assert "frame-ancestors 'none'" in page.headers["content-security-policy"]
    assert "script-src 'self'" in page.headers["content-security-policy"]
    api = client.get("/api/missions")
    assert api.headers["cache-control"] == "no-store"
    assert api.headers["x-content-type-options"] == "nosniff"


def test_failed_authentications_are_rate_limited(tmp_path):
    settings = ServerSettings(auth_failures=3, auth_window=600)
    app = create_app(
        str(tmp_path / "r.db"), token="right-token", run_engine=False, settings=settings
    )
    with local_client(app) as c:
        bad = {"Authorization": "Bearer wrong"}
        assert [c.get("/api/missions", headers=bad).status_code for _ in range(3)] == [401] * 3
        r = c.get("/api/missions", headers={"Authorization": "Bearer right-token"})
        assert r.status_code == 429 and int(r.headers["retry-after"]) > 0


def test_roles_and_the_audit_log_round_trip(tmp_path):
    ops = (
        Operator("alice", "alice-token-1", "operator"),
        Operator("bob", "bob-token-22", "viewer"),
    )
    db = str(tmp_path / "a.db")
    alice = {"Authorization": "Bearer alice-token-1"}
    bob = {"Authorization": "Bearer bob-token-22"}
    app = create_app(db, run_engine=False, settings=ServerSettings(operators=ops))
    with TestClient(app, base_url="http://localhost") as c:
        mid = c.post("/api/missions", json=GRID, headers=alice).json()["mission"]
        assert c.get(f"/api/missions/{mid}", headers=bob).status_code == 200
        r = c.post(f"/api/missions/{mid}/start", headers=bob)
        assert r.status_code == 403 and "viewer" in r.json()["detail"]
        assert c.post(f"/api/missions/{mid}/start", headers=alice).status_code == 200
        assert c.post(f"/api/missions/{mid}/start", headers=alice).status_code == 409
    again = create_app(db, run_engine=False, settings=ServerSettings(operators=ops))
    with TestClient(again, base_url="http://localhost") as c:
        log = c.get("/api/audit", headers=bob).json()  # persisted, readable by viewers
    rows = [(e["who"], e["role"], e["path"].rsplit("/", 1)[-1], e["status"]) for e in log]
    assert rows == [
        ("alice", "operator", "missions", 201),
        ("-", "-", "start", 403),
        ("alice", "operator", "start", 200),
        ("alice", "operator", "start", 409),
    ]
    assert "viewer" in log[1]["result"] and "already" not in log[2]["result"]
    assert "cannot start" in log[3]["result"] and log[0]["request"].startswith("{")
    assert all(e["at"] > 0 and e["client"] for e in log) and log[2]["mission_id"] == mid


def test_docs_work_offline(client):
    page = client.get("/docs").text
    assert "/static/swagger/swagger-ui-bundle.js" in page and "http" not in page.split("<body>")[1]
    js = client.get("/static/swagger/swagger-ui-bundle.js")
    assert js.status_code == 200 and len(js.content) > 100_000
    assert "Apache License" in client.get("/static/swagger/LICENSE").text


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl command")
def test_tls_with_certfile_and_keyfile(tmp_path):
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(
        ["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1"]
        + ["-keyout", str(key), "-out", str(cert), "-subj", "/CN=127.0.0.1"]
        + ["-addext", "subjectAltName=IP:127.0.0.1"],
        check=True,
        capture_output=True,
    )
    port = free_port()
    cmd = [sys.executable, "-m", "swarmsearch", "serve", "--port", str(port), "--sim", "0"]
    cmd += ["--db", str(tmp_path / "tls.db"), "--certfile", str(cert), "--keyfile", str(key)]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:

        def healthy() -> bool:
            try:
                ctx = ssl.create_default_context(cafile=str(cert))
                r = httpx.get(f"https://127.0.0.1:{port}/api/health", verify=ctx)
                return r.is_success
            except httpx.TransportError:
                assert proc.poll() is None, proc.stdout.read() if proc.stdout else ""
                return False

        wait_for(healthy, 30, "the HTTPS server")
        with pytest.raises(httpx.TransportError):
            httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=5)
    finally:
        proc.terminate()
        proc.wait(10)


# -- 7. UAV numbers -------------------------------------------------------------------------------
def test_uavs_count_from_one_everywhere(client, app):
    mid = _mission(client, budget_min=6, budget_max=6)
    for _ in range(30):
        app.state.service.tick(1.0)
    state = client.get(f"/api/missions/{mid}").json()
    assert [u["uav"] for u in state["uavs"]] == [1, 2, 3]
    assert {v["uav"] for v in client.get(f"/api/missions/{mid}/visits").json()} <= {1, 2, 3}
    assert [v["uav"] for v in client.get(f"/api/missions/{mid}/vehicles").json()] == [1, 2, 3]
    tel = client.get(f"/api/missions/{mid}/telemetry", params={"uav": 3}).json()
    assert tel and {t["uav"] for t in tel} == {3}
    assert set(client.get(f"/api/missions/{mid}/plans/1").json()["routes"]) <= {"1", "2", "3"}
    assert client.post(f"/api/missions/{mid}/uavs/0/rtl").status_code == 422
    r = client.post(f"/api/missions/{mid}/uavs/4/rtl")
    assert r.status_code == 404 and "UAVs 1..3" in r.json()["detail"]
    r = client.post(f"/api/missions/{mid}/uavs/3/rtl")
    assert r.json()["uavs"][2]["status"] == "rtl"
    events = client.get(f"/api/missions/{mid}/events").json()
    rtl = [e for e in events if e["kind"] == "rtl"]
    assert rtl[-1]["uav"] == 3 and rtl[-1]["message"].startswith("UAV 3 ")
    assert dataclasses.is_dataclass(ServerSettings())


def test_an_older_database_gets_the_new_columns(tmp_path):
    import sqlite3

    db = tmp_path / "old.db"
    Store(str(db)).close()
    with sqlite3.connect(db) as conn:
        conn.execute("ALTER TABLE events DROP COLUMN level")
        assert "level" not in {r[1] for r in conn.execute("PRAGMA table_info(events)")}
    Store(str(db)).close()
    with sqlite3.connect(db) as conn:
        assert "level" in {r[1] for r in conn.execute("PRAGMA table_info(events)")}
