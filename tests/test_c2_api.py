"""The C2 API in-process (FastAPI's TestClient), stepped by hand: no ticker, no wall clock."""

from __future__ import annotations

import io
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from c2support import AREA as WEB_AREA
from c2support import GRID, ZONE, local_client
from c2support import SQUARE_AREA as AREA

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    import fastapi.testclient  # noqa: F401 (its deprecation warning, silenced once)

from starlette.websockets import WebSocketDisconnect

from swarmsearch import generators
from swarmsearch.c2.app import create_app


def _create(client: Any, **body: Any) -> dict[str, Any]:
    r = client.post("/api/missions", json={**GRID, **body})
    assert r.status_code == 201, r.text
    return r.json()


def test_create_start_fly_and_history(client, app):
    m = _create(client, name="t", budget_min=6, budget_max=6)
    mid = m["mission"]
    assert m["state"] == "created" and m["plan_version"] == 1 and len(m["uavs"]) == 3
    assert client.post(f"/api/missions/{mid}/start").json()["state"] == "running"
    assert client.post(f"/api/missions/{mid}/start").status_code == 409
    for _ in range(60):
        app.state.service.tick(1.0)
    state = client.get(f"/api/missions/{mid}").json()
    assert state["clock"] == 60 and state["visited"] > 3
    assert {u["status"] for u in state["uavs"]} == {"flying"}
    plans = client.get(f"/api/missions/{mid}/plans").json()
    assert [p["reason"] for p in plans[:3]] == ["initial", "periodic", "periodic"]
    assert client.get(f"/api/missions/{mid}/plans/2").json()["version"] == 2
    assert client.get(f"/api/missions/{mid}/plans/99").status_code == 404
    visits = client.get(f"/api/missions/{mid}/visits").json()
    assert len(visits) == state["visited"] - 1 and {"node", "uav", "clock"} <= set(visits[0])
    tel = client.get(f"/api/missions/{mid}/telemetry", params={"uav": 1}).json()
    assert 50 <= len(tel) <= 61
    assert [e["kind"] for e in client.get(f"/api/missions/{mid}/events").json()] == ["started"]
    assert len(client.get(f"/api/missions/{mid}/vehicles").json()) == 3
    inst = client.get(f"/api/missions/{mid}/instance").json()
    assert len(inst["nodes"]) == 36 and len(client.get("/api/missions").json()) == 1


def test_create_from_instance_file_format(client):
    inst = generators.grid(4, 4, 400, 400, n_uavs=2, rng=0).to_dict()
    r = client.post("/api/missions", json={"instance": inst, "planner": "gb", "start": True})
    assert r.status_code == 201 and r.json()["state"] == "running"
    assert r.json()["planner"] == "gb"


@pytest.mark.parametrize(
    ("body", "status", "words"),
    [
        ({**GRID, "planner": "nope"}, 422, "choose from: cv-opt, cv-ax, gb, dp"),
        ({**GRID, "bogus": 1}, 422, "unknown field 'bogus'"),
        (
            {"instance": {"nodes": [[0, 0]], "source": 0, "speed": 1}},
            422,
            "budgets: Field required",
        ),
        (
            {"instance": {"nodes": [[0, 0]], "source": 0, "speed": 1, "budgets": [-1]}},
            422,
            "greater than 0",
        ),
        (
            {
                "instance": {
                    "nodes": [[0, 0], [5000, 0]],
                    "source": 0,
                    "speed": 10,
                    "budgets": [100],
                    "starts": [1],
                }
            },
            422,
            "cannot fly home",
        ),
        ({**GRID, "rows": 1000, "cols": 1000}, 422, "server takes"),
        ({**GRID, "reserve": 1.5}, 422, "reserve"),
        ({"name": "nothing"}, 422, "exactly one of"),
        ({**GRID, "fleet": "mavlink"}, 422, "needs a geographic instance"),
        ({**GRID, "sim": {"variability": 2}}, 422, "variability"),
        ({**GRID, "planner": "p1"}, 422, "limited to 30 nodes"),
        ([1, 2], 422, "dict"),
    ],
)
def test_bad_requests_are_4xx_and_change_nothing(client, body, status, words):
    r = client.post("/api/missions", json=body)
    assert r.status_code == status and words in r.text, r.text
    assert client.get("/api/missions").json() == []


def test_malformed_json_is_422(client):
    r = client.post(
        "/api/missions", content=b"{not json", headers={"content-type": "application/json"}
    )
    assert r.status_code == 422 and "JSON" in r.text


def test_commands_faults_and_clear_errors(client, app):
    mid = _create(client, start=True, budget_min=6, budget_max=6)["mission"]
    tick = app.state.service.tick
    for _ in range(20):
        tick(1.0)
    assert client.get("/api/missions/nope").status_code == 404
    r = client.post(f"/api/missions/{mid}/uavs/9/rtl")
    assert r.status_code == 404 and "unknown UAV 9" in r.json()["detail"]
    r = client.post(f"/api/missions/{mid}/faults", json={"kind": "meteor", "uav": 1})
    assert r.status_code == 422 and "kind: Input should be" in r.json()["detail"]
    before = client.get(f"/api/missions/{mid}/plans").json()
    assert client.post(f"/api/missions/{mid}/faults", json={"kind": "lost", "uav": 1}).is_success
    assert client.post(f"/api/missions/{mid}/faults", json={"kind": "join"}).json()["uav"] == 4
    for _ in range(8):
        tick(1.0)
    state = client.get(f"/api/missions/{mid}").json()
    assert state["uavs"][0]["status"] == "lost" and len(state["uavs"]) == 4
    reasons = [p["reason"] for p in client.get(f"/api/missions/{mid}/plans").json()]
    assert len(reasons) > len(before) and "UAV 4 joined" in reasons and "UAV 1 lost" in reasons
    assert client.post(f"/api/missions/{mid}/uavs/2/rtl").json()["uavs"][1]["status"] == "rtl"
    assert client.post(f"/api/missions/{mid}/uavs/2/rtl").status_code == 409
    assert client.post(f"/api/missions/{mid}/pause").json()["state"] == "paused"
    assert client.post(f"/api/missions/{mid}/pause").status_code == 409
    assert client.post(f"/api/missions/{mid}/resume").json()["state"] == "running"
    assert client.post(f"/api/missions/{mid}/rtl").is_success
    assert client.post(f"/api/missions/{mid}/abort").json()["state"] == "aborted"
    for _ in range(600):
        tick(1.0)
    final = client.get(f"/api/missions/{mid}").json()
    assert {u["status"] for u in final["uavs"]} <= {"home", "lost", "idle"}
    kinds = {e["kind"] for e in client.get(f"/api/missions/{mid}/events").json()}
    assert {"fault", "lost", "joined", "rtl", "paused", "resumed", "aborted"} <= kinds


def test_stream_sends_state_and_events(client, app):
    mid = _create(client, start=True)["mission"]
    with client.websocket_connect(f"ws://localhost/api/missions/{mid}/stream") as ws:
        first = ws.receive_json()
        assert first["type"] == "state" and first["clock"] == 0
        client.post(f"/api/missions/{mid}/pause")
        msgs = [ws.receive_json(), ws.receive_json()]
        assert msgs[0]["type"] == "event" and msgs[0]["kind"] == "paused"
        assert msgs[1]["type"] == "state" and msgs[1]["state"] == "paused"
        app.state.service.tick(1.0)
        assert ws.receive_json()["clock"] == 1.0
    with (
        pytest.raises(WebSocketDisconnect),
        client.websocket_connect("ws://localhost/api/missions/x/stream") as ws,
    ):
        ws.receive_json()


def test_token_guards_control_endpoints_and_stream(tmp_path):
    app = create_app(str(tmp_path / "t.db"), token="s3cret-token", run_engine=False, demo_uavs=2)
    with local_client(app) as c:
        assert c.get("/api/health").json()["auth"] is True
        assert c.get("/openapi.json").status_code == 200
        assert c.get("/api/missions").status_code == 401
        assert c.post("/api/missions", json=GRID).status_code == 401
        bad = {"Authorization": "Bearer wrong"}
        assert c.get("/api/missions", headers=bad).status_code == 401
        good = {"Authorization": "Bearer s3cret-token"}
        (demo,) = c.get("/api/missions", headers=good).json()
        assert demo["state"] == "running" and len(demo["uavs"]) == 2
        mid = demo["mission"]
        assert c.post(f"/api/missions/{mid}/pause").status_code == 401
        assert c.post(f"/api/missions/{mid}/pause", headers=good).status_code == 200
        with c.websocket_connect(f"ws://localhost/api/missions/{mid}/stream") as ws:
            ws.send_json({"type": "auth", "token": "wrong-token"})
            with pytest.raises(WebSocketDisconnect):
                ws.receive_json()
        with c.websocket_connect(f"ws://localhost/api/missions/{mid}/stream") as ws:
            ws.send_json({"type": "auth", "token": "s3cret-token"})
            assert ws.receive_json()["mission"] == mid


def test_openapi_and_page(client):
    paths = client.get("/openapi.json").json()["paths"]
    for p in ("/api/missions", "/api/missions/{mid}/start", "/api/missions/{mid}/uavs/{uav}/rtl"):
        assert p in paths
    assert "swarmsearch C2" in client.get("/").text


def test_geojson_area(client):
    body = {"geojson": AREA, "launch": [47.37, 8.54], "budgets": [600, 600], "spacing": 150}
    r = client.post("/api/missions", json=body)  # swarmsearch.geo and pyproj are required
    assert r.status_code == 201, r.text
    uav = r.json()["uavs"][0]
    assert uav["lon"] == pytest.approx(8.54) and uav["lat"] == pytest.approx(47.37)
    bad = client.post("/api/missions", json={**body, "geojson": {"type": "Polygon"}})
    assert bad.status_code == 422
    assert client.post("/api/missions", json={**body, "launch": "here"}).status_code == 422
    assert len(client.get("/api/missions").json()) == 1


def test_restart_in_process_keeps_everything(tmp_path):
    db = str(tmp_path / "r.db")
    app = create_app(db, run_engine=False)
    with local_client(app) as c:
        mid = c.post("/api/missions", json={**GRID, "start": True}).json()["mission"]
        for _ in range(20):
            app.state.service.tick(1.0)
        c.post(f"/api/missions/{mid}/faults", json={"kind": "join", "budget": 300})
        for _ in range(20):
            app.state.service.tick(1.0)
        before = c.get(f"/api/missions/{mid}").json()
        visits = c.get(f"/api/missions/{mid}/visits").json()
    again = create_app(db, run_engine=False)
    with local_client(again) as c:
        after = c.get(f"/api/missions/{mid}").json()
        assert after["state"] == "running" and after["clock"] == before["clock"]
        assert c.get(f"/api/missions/{mid}/visits").json() == visits
        assert c.get(f"/api/missions/{mid}/plans").json()[-1]["reason"] == "server restarted"
        assert [u["x"] for u in after["uavs"]] == [u["x"] for u in before["uavs"]]
        assert len(c.get(f"/api/missions/{mid}/instance").json()["budgets"]) == 4
        for _ in range(1000):
            again.state.service.tick(1.0)
        assert c.get(f"/api/missions/{mid}").json()["state"] == "completed"


def test_a_failed_save_loses_nothing(client, app, monkeypatch):
    mid = _create(client, start=True)["mission"]
    service = app.state.service
    real = service.store.save

    def broken(*args: Any, **kw: Any) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(service.store, "save", broken)
    for _ in range(30):
        service.tick(1.0)  # logged, not raised: the mission flies on
    monkeypatch.setattr(service.store, "save", real)
    service.tick(1.0)
    visited = client.get(f"/api/missions/{mid}").json()["visited"]
    assert visited > 1 and len(client.get(f"/api/missions/{mid}/visits").json()) == visited - 1


def test_replan_and_export_endpoints(tmp_path: Path) -> None:
    """The two endpoints the page added, without a browser (TestClient, no ticker)."""

    from swarmsearch.c2.app import create_app

    app = create_app(str(tmp_path / "api.db"), run_engine=False)
    with local_client(app) as c:
        body = {"geojson": WEB_AREA, "launch": [47.3688, 8.5388], "budgets": [500.0, 600.0]}
        r = c.post("/api/missions", json={**body, "spacing": 120, "planner": "gb"})
        assert r.status_code == 201, r.text
        mid = r.json()["mission"]
        r = c.post(f"/api/missions/{mid}/replan")
        assert r.status_code == 409 and "created" in r.json()["detail"]
        for fmt, ext in [
            ("qgc", ".plan"),
            ("wpl", ".waypoints"),
            ("kml", ".kml"),
            ("geojson", ".geojson"),
            ("dji", ".kmz"),
        ]:
            r = c.get(f"/api/missions/{mid}/export", params={"format": fmt})
            assert r.status_code == 200, r.text
            assert r.headers["content-type"] == "application/zip"
            assert f'-v1-{fmt}.zip"' in r.headers["content-disposition"]
            names = zipfile.ZipFile(io.BytesIO(r.content)).namelist()
            assert names and all(n.endswith(ext) for n in names), names
        assert c.post(f"/api/missions/{mid}/start").status_code == 200
        app.state.service.tick(15.0)
        r = c.post(f"/api/missions/{mid}/replan")
        assert r.status_code == 200 and r.json()["plan_version"] == 2
        plans = c.get(f"/api/missions/{mid}/plans").json()
        assert plans[-1]["reason"] == "operator"
        r = c.get(f"/api/missions/{mid}/export", params={"format": "wpl"})
        assert r.status_code == 200 and '-v2-wpl.zip"' in r.headers["content-disposition"]
        r = c.get(f"/api/missions/{mid}/export", params={"format": "wpl", "version": 1})
        assert r.status_code == 200 and '-v1-wpl.zip"' in r.headers["content-disposition"]
        r = c.get(f"/api/missions/{mid}/export", params={"format": "wpl", "version": 9})
        assert r.status_code == 404 and "no plan version 9" in r.json()["detail"]
        r = c.get(f"/api/missions/{mid}/export", params={"format": "shp"})
        assert r.status_code == 422 and "unknown export format" in r.json()["detail"]
        plain = {
            "generator": "grid",
            "rows": 3,
            "cols": 3,
            "width": 300,
            "height": 300,
            "n_uavs": 2,
            "budget_min": 5,
            "budget_max": 6,
        }
        other = c.post("/api/missions", json=plain).json()["mission"]
        r = c.get(f"/api/missions/{other}/export")
        assert r.status_code == 422 and "no geographic frame" in r.json()["detail"]
        assert c.post("/api/missions/nope/replan").status_code == 404
        assert c.get("/api/missions/nope/export").status_code == 404
        assert c.get("/static/app.js").status_code == 200


def _drawn_routes(client: Any, mid: str) -> dict[int, tuple[list[tuple[float, float]], list[int]]]:
    """Per UAV with a route left: the polyline the page draws (local metres) and its nodes.

    Built from the state alone as the page builds it: the UAV's position, then for each
    node left of its route (the plan's route, the last ``route_left`` nodes) the leg's
    via-points (``vias``, lon/lat) and the node.
    """
    from swarmsearch import geo
    from swarmsearch.instance import Instance

    inst = Instance.from_dict(client.get(f"/api/missions/{mid}/instance").json())
    frame = geo.frame_of(inst)
    state = client.get(f"/api/missions/{mid}").json()
    plan = client.get(f"/api/missions/{mid}/plans/{state['plan_version']}").json()
    out = {}
    for u in state["uavs"]:
        route = plan["routes"].get(str(u["uav"]), [])
        route = route[len(route) - u["route_left"] :] if u["route_left"] else []
        if u["status"] not in ("idle", "flying", "holding") or not route:
            continue
        assert set(u["vias"]) <= {str(i) for i in range(len(route))}, (u["vias"], route)
        path = [(u["x"], u["y"])]
        for i, node in enumerate(route):
            vias = np.array(u["vias"].get(str(i), []), dtype=float).reshape(-1, 2)
            path += [(float(x), float(y)) for x, y in frame.from_lonlat(vias)]
            path.append((float(inst.coords[node][0]), float(inst.coords[node][1])))
        out[u["uav"]] = (path, route)
    return out


def test_the_state_draws_routes_round_a_no_fly_zone(client, app):
    """The routes the state carries (via-points of the detoured legs) keep out of the zone
    grown by its margin, checked with shapely on the zone itself, planned and in flight;
    flown straight, the same routes would cross it."""
    import shapely
    from shapely.geometry import LineString, Point, shape

    from swarmsearch import geo
    from swarmsearch.instance import Instance

    body = {"geojson": WEB_AREA, "launch": [47.3688, 8.5388], "budgets": [1500.0] * 2}
    body |= {"spacing": 90.0, "planner": "gb", "exclusions": ZONE}
    r = client.post("/api/missions", json=body)
    assert r.status_code == 201, r.text
    mid = r.json()["mission"]
    inst = Instance.from_dict(client.get(f"/api/missions/{mid}/instance").json())
    zone = shapely.transform(shape(ZONE), geo.frame_of(inst).from_lonlat)
    keep_out = zone.buffer(geo.ZONE_MARGIN - 0.5)  # the margin, less what rounding may take
    seen_detours = 0
    for step in range(3):
        drawn = _drawn_routes(client, mid)
        assert drawn, f"no routes left to check at step {step}"
        for k, (path, route) in drawn.items():
            line = LineString(path)
            assert line.intersection(keep_out).length == 0.0, (k, step)
            # every node of the route in order, and only those besides via-points
            nodes = [tuple(map(float, inst.coords[v])) for v in route]
            at = [path.index(p, 1) for p in nodes]
            assert at == sorted(at) and len(path) - 1 - len(nodes) >= 0
            assert all(Point(p).distance(zone) > 0 for p in path)
            straight = LineString([path[0], *nodes])
            seen_detours += int(straight.intersects(zone))
        for u in client.get(f"/api/missions/{mid}").json()["uavs"]:
            # the time straight home is the instance's (round the zone, landing included)
            k, home = u["uav"] - 1, inst.coords[inst.source]
            legs = inst.time_between((u["x"], u["y"]), home, k)
            want = legs + inst.landing_time[k] if legs > 0 or u["status"] != "idle" else 0.0
            assert u["home_time"] == pytest.approx(want, abs=0.1), (u, want)
        if step == 0:
            assert client.post(f"/api/missions/{mid}/start").status_code == 200
        for _ in range(40):
            app.state.service.tick(1.0)
    assert seen_detours > 0, "the zone is in no route's way: the test checks nothing"


def test_the_operator_sets_the_wind_and_the_mission_replans_with_it(client, app):
    """POST /wind: both forms, the replan it causes, the event, and bad winds refused."""
    m = _create(client, name="w", budget_min=6, budget_max=6)
    mid = m["mission"]
    assert m["wind"] == [0.0, 0.0]
    assert client.post(f"/api/missions/{mid}/start").status_code == 200
    app.state.service.tick(1.0)
    before = client.get(f"/api/missions/{mid}").json()["plan_version"]
    r = client.post(f"/api/missions/{mid}/wind", json={"speed": 4.0, "from_deg": 270.0})
    assert r.status_code == 200, r.text
    wx, wy = r.json()["wind"]
    assert abs(wx - 4.0) < 1e-9 and abs(wy) < 1e-9  # a west wind blows towards the east
    app.state.service.tick(1.0)
    after = client.get(f"/api/missions/{mid}").json()
    assert after["plan_version"] > before
    inst = client.get(f"/api/missions/{mid}/instance").json()
    assert inst["wind"] == [wx, wy]
    events = client.get(f"/api/missions/{mid}/events").json()
    assert any(e["kind"] == "wind" and "from 270" in e["message"] for e in events)
    r = client.post(f"/api/missions/{mid}/wind", json={"wind": [-2.0, 1.5]})
    assert r.status_code == 200 and r.json()["wind"] == [-2.0, 1.5]
    for bad in (
        {"wind": [50.0, 0.0]},  # faster than the UAVs
        {"speed": 3.0},  # no direction
        {"wind": [1.0, 2.0], "speed": 3.0, "from_deg": 10.0},  # both forms
        {"wind": [1.0]},
    ):
        r = client.post(f"/api/missions/{mid}/wind", json=bad)
        assert r.status_code == 422, (bad, r.text)
        assert len(r.json()["detail"].splitlines()) == 1
    r = client.post(
        f"/api/missions/{mid}/wind",
        content=b'{"wind": [NaN, 0]}',
        headers={"content-type": "application/json"},
    )
    assert r.status_code == 422
    assert client.get(f"/api/missions/{mid}/instance").json()["wind"] == [-2.0, 1.5]
