"""The page's server side without a browser: offline tiles, sightings, alert acknowledgements.

FastAPI's TestClient, no ticker. The MBTiles file is made here with sqlite3 and two
generated PNGs of known colours, so a tile that comes back from the wrong row (TMS vs
XYZ) or the wrong zoom is told apart by its pixels.
"""

from __future__ import annotations

import io
import json
import sqlite3
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import pytest

from c2support import AREA, local_client

pytest.importorskip("fastapi")
pytest.importorskip("httpx")
Image = pytest.importorskip("PIL.Image")

from swarmsearch.c2.app import create_app  # noqa: E402

RED = (200, 0, 0)
BLUE = (0, 0, 200)


def png(colour: tuple[int, int, int]) -> bytes:
    buf = io.BytesIO()
    Image.new("RGB", (256, 256), colour).save(buf, format="PNG")
    return buf.getvalue()


def make_mbtiles(path: Path) -> Path:
    """Zoom 1: the north-west tile (XYZ 1/0/0) red, the south-west one (XYZ 1/0/1) blue."""
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE metadata (name TEXT, value TEXT)")
    db.execute(
        "CREATE TABLE tiles (zoom_level INTEGER, tile_column INTEGER, tile_row INTEGER,"
        " tile_data BLOB)"
    )
    meta = {"name": "test map", "format": "png", "bounds": "-180,-85,180,85", "attribution": "me"}
    db.executemany("INSERT INTO metadata VALUES (?, ?)", meta.items())
    # TMS rows count from the south: XYZ y=0 is TMS row 1 at zoom 1
    db.execute("INSERT INTO tiles VALUES (1, 0, 1, ?)", (png(RED),))
    db.execute("INSERT INTO tiles VALUES (1, 0, 0, ?)", (png(BLUE),))
    db.commit()
    db.close()
    return path


def colour_of(data: bytes) -> tuple[int, int, int]:
    return tuple(Image.open(io.BytesIO(data)).convert("RGB").getpixel((128, 128)))  # type: ignore[return-value]


def test_mbtiles_served_in_xyz_numbering(tmp_path: Path) -> None:
    tiles = make_mbtiles(tmp_path / "base.mbtiles")
    app = create_app(str(tmp_path / "c2.db"), run_engine=False, basemap=str(tiles))
    with local_client(app) as c:
        north = c.get("/tiles/1/0/0")
        assert north.status_code == 200 and north.headers["content-type"] == "image/png"
        assert colour_of(north.content) == RED
        assert colour_of(c.get("/tiles/1/0/1").content) == BLUE
        assert c.get("/tiles/1/1/0").status_code == 204  # not in the file: nothing to draw
        assert c.get("/tiles/1/2/0").status_code == 404  # outside zoom 1
        assert c.get("/tiles/99/0/0").status_code == 422
        info = c.get("/api/basemap").json()
        assert info["online"] is None
        assert info["offline"]["url"] == "/tiles/{z}/{x}/{y}"
        assert (info["offline"]["minzoom"], info["offline"]["maxzoom"]) == (1, 1)
        assert info["offline"]["bounds"] == [-180, -85, 180, 85]


def test_no_basemap_and_online_template(tmp_path: Path) -> None:
    url = "https://tile.example.org/{z}/{x}/{y}.png"
    app = create_app(str(tmp_path / "c2.db"), run_engine=False, tiles=url)
    with local_client(app) as c:
        assert c.get("/tiles/0/0/0").status_code == 404
        assert c.get("/api/basemap").json() == {"offline": None, "online": url}


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--basemap", "missing.mbtiles"], "no such file"),
        (["--basemap", "notes.txt"], "not an MBTiles file"),
        (["--tiles", "ftp://x/{z}/{x}.png"], "not a tile URL template"),
    ],
)
def test_serve_refuses_bad_basemaps(tmp_path: Path, args: list[str], needle: str) -> None:
    (tmp_path / "notes.txt").write_text("hello")
    done = subprocess.run(
        [sys.executable, "-m", "swarmsearch", "serve", "--db", "c2.db", "--sim", "0", *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2, done.stderr
    assert needle in done.stderr and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


@pytest.fixture
def geo_client(tmp_path: Path) -> Any:
    app = create_app(str(tmp_path / "c2.db"), run_engine=False)
    with local_client(app) as c:
        body = {
            "geojson": AREA,
            "launch": [47.3688, 8.5388],
            "budgets": [600.0, 600.0],
            "spacing": 150.0,
            "planner": "gb",
        }
        r = c.post("/api/missions", json=body)
        assert r.status_code == 201, r.text
        c.mid = r.json()["mission"]  # type: ignore[attr-defined]
        yield c


def test_sighting_is_saved_located_exported_and_logged(geo_client: Any) -> None:
    c, mid = geo_client, geo_client.mid
    lat, lon = 47.3725, 8.5440
    r = c.post(
        f"/api/missions/{mid}/sightings",
        json={"lat": lat, "lon": lon, "uav": 2, "note": "red jacket", "photo": "img_0042.jpg"},
    )
    assert r.status_code == 201, r.text
    s = r.json()
    # about 390 m east and 410 m north of launch (1e-3 deg lat = 111 m, lon = 75 m here)
    assert 350 < s["x"] < 430 and 370 < s["y"] < 450
    assert (s["uav"], s["note"], s["photo"]) == (2, "red jacket", "img_0042.jpg")
    # posted as x/y: lat/lon come back
    s2 = c.post(f"/api/missions/{mid}/sightings", json={"x": s["x"], "y": s["y"]}).json()
    assert abs(s2["lat"] - lat) < 1e-7 and abs(s2["lon"] - lon) < 1e-7
    assert [x["id"] for x in c.get(f"/api/missions/{mid}/sightings").json()] == [s["id"], s2["id"]]
    events = c.get(f"/api/missions/{mid}/events").json()
    logged = [e for e in events if e["kind"] == "sighting"]
    assert (
        len(logged) == 2
        and "UAV 2" in logged[0]["message"]
        and "red jacket" in logged[0]["message"]
    )
    assert logged[0]["uav"] == 2  # the API counts UAVs from 1, as the message does
    gj = json.loads(c.get(f"/api/missions/{mid}/sightings/export?format=geojson").content)
    assert gj["features"][0]["geometry"]["coordinates"] == [lon, lat]
    kml = c.get(f"/api/missions/{mid}/sightings/export?format=kml")
    root = ET.fromstring(kml.content)
    coords = root.findall(".//{http://www.opengis.net/kml/2.2}coordinates")
    assert len(coords) == 2
    assert [float(v) for v in coords[0].text.split(",")[:2]] == pytest.approx([lon, lat])


@pytest.mark.parametrize(
    "body",
    [
        {"lat": 47.37},
        {"lat": 91.0, "lon": 8.5},
        {"lat": 47.3, "lon": 8.5, "x": 1.0, "y": 2.0},
        {"x": 1e9, "y": 0.0},
        {"x": 0.0, "y": 0.0, "uav": 0},
        {"x": 0.0, "y": 0.0, "colour": "red"},
    ],
)
def test_bad_sightings_are_refused_and_change_nothing(
    geo_client: Any, body: dict[str, Any]
) -> None:
    c, mid = geo_client, geo_client.mid
    r = c.post(f"/api/missions/{mid}/sightings", json=body)
    assert r.status_code == 422, r.text
    assert c.get(f"/api/missions/{mid}/sightings").json() == []


def test_sighting_of_unknown_uav_is_404(geo_client: Any) -> None:
    c, mid = geo_client, geo_client.mid
    r = c.post(f"/api/missions/{mid}/sightings", json={"x": 0.0, "y": 0.0, "uav": 3})
    assert r.status_code == 404 and "UAVs 1..2" in r.json()["detail"]
    assert c.get(f"/api/missions/{mid}/sightings").json() == []


def test_latlon_sighting_needs_a_geographic_mission(tmp_path: Path) -> None:
    app = create_app(str(tmp_path / "c2.db"), run_engine=False, demo_uavs=2)
    with local_client(app) as c:
        mid = c.get("/api/missions").json()[0]["mission"]
        r = c.post(f"/api/missions/{mid}/sightings", json={"lat": 47.0, "lon": 8.0})
        assert r.status_code == 422 and "x, y" in r.json()["detail"]
        ok = c.post(f"/api/missions/{mid}/sightings", json={"x": 10.0, "y": 20.0}).json()
        assert ok["lat"] is None and (ok["x"], ok["y"]) == (10.0, 20.0)


def test_alert_ack_records_who_and_when(geo_client: Any) -> None:
    c, mid = geo_client, geo_client.mid
    r = c.post(
        f"/api/missions/{mid}/alerts/ack",
        json={"key": "lost:2", "who": "IC Meier", "title": "UAV 2 lost"},
    )
    assert r.status_code == 201, r.text
    acks = c.get(f"/api/missions/{mid}/alerts/acks").json()
    assert [(a["key"], a["who"]) for a in acks] == [("lost:2", "IC Meier")]
    assert acks[0]["at"] > 1.7e9  # a UTC epoch time
    events = c.get(f"/api/missions/{mid}/events").json()
    assert any(e["kind"] == "alert_ack" and "IC Meier" in e["message"] for e in events)
    for bad in ({"key": "lost:2", "who": ""}, {"key": "", "who": "x"}, {"key": "k", "who": "   "}):
        assert c.post(f"/api/missions/{mid}/alerts/ack", json=bad).status_code == 422
    assert len(c.get(f"/api/missions/{mid}/alerts/acks").json()) == 1


def test_loiter_sends_one_uav_and_the_others_replan_without_it(geo_client: Any) -> None:
    """The UAV flies to the waypoint nearest the point, holds there, and no replan takes it."""
    c, mid = geo_client, geo_client.mid
    app_service = c.app.state.service
    assert c.post(f"/api/missions/{mid}/loiter-missing").status_code in (404, 405)
    r = c.post(f"/api/missions/{mid}/uavs/1/loiter", json={"x": 300.0, "y": 300.0})
    assert r.status_code == 409  # not started yet
    assert c.post(f"/api/missions/{mid}/start").status_code == 200
    app_service.tick(5.0)
    inst = c.get(f"/api/missions/{mid}/instance").json()
    xy = inst["nodes"]
    want = min(range(len(xy)), key=lambda i: (xy[i][0] - 300) ** 2 + (xy[i][1] - 300) ** 2)
    r = c.post(f"/api/missions/{mid}/uavs/1/loiter", json={"x": 300.0, "y": 300.0})
    assert r.status_code == 200, r.text
    st = r.json()
    assert st["uavs"][0]["loiter"] == want
    assert st["uavs"][0]["route_left"] == 1
    plans = c.get(f"/api/missions/{mid}/plans").json()
    assert plans[-1]["reason"] == "UAV 1 sent to the target"
    assert "1" not in plans[-1]["routes"]  # the others were replanned without it
    for _ in range(120):
        app_service.tick(5.0)
        u0 = c.get(f"/api/missions/{mid}").json()["uavs"][0]
        if u0["status"] != "flying":
            break
    assert u0["status"] in ("holding", "rtl")
    if u0["status"] == "holding":
        assert (u0["x"], u0["y"]) == pytest.approx(tuple(xy[want]), abs=0.01)
    later = c.get(f"/api/missions/{mid}/plans").json()
    assert all("1" not in p["routes"] for p in later[len(plans) - 1 :])
    events = c.get(f"/api/missions/{mid}/events").json()
    assert any(e["kind"] == "loiter" for e in events)
    bad = c.post(
        f"/api/missions/{mid}/uavs/1/loiter",
        content=b'{"x": NaN, "y": 0}',
        headers={"content-type": "application/json"},
    )
    assert bad.status_code == 422


def test_non_finite_numbers_are_a_clear_422(geo_client: Any) -> None:
    c, mid = geo_client, geo_client.mid
    for body in (b'{"x": NaN, "y": 0}', b'{"lat": Infinity, "lon": 8.5}'):
        r = c.post(
            f"/api/missions/{mid}/sightings",
            content=body,
            headers={"content-type": "application/json"},
        )
        assert r.status_code == 422
        assert "finite" in r.json()["detail"]
    assert c.get(f"/api/missions/{mid}/sightings").json() == []
