"""The C2 web page in a real browser: Playwright driving Debian's Chromium headless.

A real ``swarmsearch serve`` process (loopback, tmp database, high speedup) is driven
from the page only: create a mission from a GeoJSON area, start it, watch the UAVs
move and the coverage rise, inject a fault and see the replan, RTL one UAV and see it
land, replan on demand, download the mission files; error details and the token
prompt. Screenshots: ``c2-page.png`` and ``c2-page-create.png``, written to ``docs/``
with ``C2_WEB_SCREENSHOTS=1`` (else to a temporary directory).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import time
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

import c2support
from c2support import AREA, CSRF, ZONE, free_port, wait_for
from needs import need_module, unavailable

CHROMIUM = "/usr/bin/chromium"
if not os.path.exists(CHROMIUM):
    unavailable(f"{CHROMIUM} is missing (apt-get install chromium)", module=True)
sync_api = need_module("playwright.sync_api", "pip install -e '.[dev]'")

ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
DOCS = Path(__file__).resolve().parents[1] / "docs"
#: Screenshots go to docs/ with C2_WEB_SCREENSHOTS=1, else to a temporary directory.
SAVE_DOCS = os.environ.get("C2_WEB_SCREENSHOTS") == "1"
SPEEDUP = "20"
#: How the server's own messages count UAVs (from 1, like the page, the CLI and the files).
SERVER_UAV_BASE = 1
TOKEN = "web-token-456"
LAUNCH = "47.3688, 8.5388"
# what the page knows, for failure messages (app.js exposes its state as window.__c2)
DEBUG_JS = (
    "JSON.stringify({plan: __c2.planVersion, state: __c2.state && __c2.state.plan_version,"
    " clock: __c2.state && __c2.state.clock, conn: document.getElementById('conn').textContent,"
    " messages: document.getElementById('messages').innerText})"
)


@contextlib.contextmanager
def serve(db: Path, *extra: str) -> Iterator[str]:
    """Run ``swarmsearch serve`` on a free loopback port until healthy; yield its URL."""
    port = free_port()
    with c2support.serve(db, port, "--speedup", SPEEDUP, *extra):
        yield f"http://127.0.0.1:{port}"


@pytest.fixture(scope="module")
def shots(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return DOCS if SAVE_DOCS else tmp_path_factory.mktemp("shots")


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    with serve(tmp_path_factory.mktemp("c2web") / "c2.db", "--sim", "0") as url:
        yield url


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            yield b
        finally:
            b.close()


class Page:
    """A page with every console error and page error collected."""

    def __init__(self, browser: Any, url: str) -> None:
        self.ctx = browser.new_context(
            viewport={"width": 1440, "height": 1000}, accept_downloads=True
        )
        self.page = self.ctx.new_page()
        self.errors: list[str] = []
        self.page.on("console", lambda m: m.type == "error" and self.errors.append(m.text))
        self.page.on("pageerror", lambda e: self.errors.append(f"pageerror: {e}"))
        self.page.goto(url)
        self.page.wait_for_selector("body[data-ready=yes]", timeout=20000)

    def close(self) -> None:
        self.ctx.close()


@pytest.fixture
def page(browser: Any, server: str) -> Iterator[Page]:
    """A fresh page (its own browser context) on the shared server, for one test."""
    p = Page(browser, server)
    try:
        yield p
    finally:
        p.close()


@pytest.fixture
def missions(server: str) -> Iterator[list[str]]:
    """The missions a test creates; aborted afterwards so they stop using the machine."""
    made: list[str] = []
    yield made
    for mid in made:
        httpx.post(
            f"{server}/api/missions/{mid}/abort", headers=CSRF, timeout=10
        )  # 409 if already over


def _fleet(pg: Any) -> list[dict[str, Any]]:
    rows = pg.eval_on_selector_all(
        "#fleet .uav",
        "rows => rows.map(r => ({uav: +r.dataset.uav, status: r.dataset.status,"
        " x: +r.dataset.x, y: +r.dataset.y, battery: +r.dataset.battery,"
        " text: r.innerText}))",
    )
    return list(rows)


def _value(pg: Any, sel: str) -> float:
    return float(pg.get_attribute(sel, "data-value") or 0)


def _messages(pg: Any) -> str:
    return str(pg.inner_text("#messages"))


#: The "New mission" form for the test area: GeoJSON source, DP, four UAVs, not started.
AREA_FORM: dict[str, Any] = {
    "source": "geojson",
    "planner": "dp",
    "start": False,
    "launch": LAUNCH,
    "uavs": "4",
    "name": "web test area",
}


def _create(pg: Any, tmp: Path, *, source: str, planner: str, start: bool, **fields: str) -> None:
    pg.click("#new-mission-btn")
    pg.check(f'input[name="source"][value="{source}"]')
    if source == "geojson":
        area = tmp / "area.geojson"
        area.write_text(json.dumps(AREA))
        pg.set_input_files("#c-geojson", str(area))
    for key, value in fields.items():
        pg.fill(f"#c-{key}", value)
    pg.select_option("#c-planner", planner)
    pg.set_checked("#c-start", start)


def _clock(pg: Any) -> float:
    """The mission clock of the page's last state message (mission seconds)."""
    return float(pg.evaluate("__c2.state ? __c2.state.clock : -1"))


def _selected(pg: Any) -> str:
    return str(pg.eval_on_selector("#mission-select", "s => s.value"))


def _submit(pg: Any, missions: list[str]) -> str:
    """Submit the "New mission" form; wait until the page shows the new mission; its id.

    Other tests' missions live on the same server: the new one is the id the mission
    list did not hold before. It is added to ``missions``.
    """
    known = set(pg.eval_on_selector_all("#mission-select option", "os => os.map(o => o.value)"))
    pg.click("#create-submit")
    pg.wait_for_selector("#create-dialog", state="hidden", timeout=20000)
    mid = wait_for(
        lambda: _selected(pg) not in known and _selected(pg), 20, "the new mission to show"
    )
    missions.append(mid)
    wait_for(
        lambda: pg.evaluate("__c2.state && __c2.state.mission") == mid,
        20,
        f"the page to show mission {mid}",
    )
    return str(mid)


def _create_and_start(
    pg: Any, tmp: Path, missions: list[str]
) -> tuple[dict[int, tuple[float, float]], float]:
    """Create the test area's mission from the page and start it.

    Returns the UAVs' positions and the coverage before the start; the mission is added
    to ``missions``.
    """
    _create(pg, tmp, **AREA_FORM, spacing="80", bmin="8", bmax="10")
    _submit(pg, missions)
    wait_for(lambda: len(_fleet(pg)) == 4, 20, "four UAVs in the fleet panel")
    wait_for(lambda: pg.get_attribute("#m-state", "data-value") == "created", 20, "created")
    assert "created" in _messages(pg)
    before = {u["uav"]: (u["x"], u["y"]) for u in _fleet(pg)}
    coverage = _value(pg, "#m-coverage")
    pg.click("#btn-start")
    wait_for(lambda: pg.get_attribute("#m-state", "data-value") == "running", 20, "running")
    wait_for(lambda: pg.get_attribute("#conn", "data-state") == "live", 20, "a live stream")
    return before, coverage


def _fly(pg: Any, tmp: Path, missions: list[str]) -> None:
    """A mission of the page's own, started from the page, with every UAV flying."""
    _create_and_start(pg, tmp, missions)
    wait_for(
        lambda: all(u["status"] == "flying" for u in _fleet(pg)),
        20,
        "every UAV to fly",
        lambda: str(_fleet(pg)),
    )


# -- the tests: one server and one browser, but every test has its own page and mission --------
def test_page_loads_without_console_errors(browser: Any, tmp_path: Path, shots: Path) -> None:
    with serve(tmp_path / "empty.db", "--sim", "0") as url:  # a server without missions
        page = Page(browser, url)
        try:
            pg = page.page
            planners = pg.eval_on_selector_all("#c-planner option", "os => os.map(o => o.value)")
            assert "dp" in planners and "gb" in planners
            assert "no missions" in pg.inner_text("#mission-select")
            assert pg.is_visible("#map") and pg.is_visible("#btn-start")
            assert pg.is_disabled("#btn-start")  # no mission yet
            _create(pg, tmp_path, **AREA_FORM, spacing="100", bmin="5", bmax="7")
            pg.screenshot(path=str(shots / "c2-page-create.png"))
            pg.click("#create-cancel")
            assert not pg.is_visible("#create-dialog")
            assert page.errors == []
        finally:
            page.close()


def test_mission_from_page_flies(page: Page, tmp_path: Path, missions: list[str]) -> None:
    pg = page.page
    before, cov0 = _create_and_start(pg, tmp_path, missions)

    def moved() -> bool:
        now = _fleet(pg)
        return all(
            abs(u["x"] - before[u["uav"]][0]) + abs(u["y"] - before[u["uav"]][1]) > 20 for u in now
        )

    wait_for(moved, 20, "every UAV to move")
    wait_for(lambda: _value(pg, "#m-coverage") > cov0 + 0.05, 30, "coverage to rise")
    positions = [(u["x"], u["y"]) for u in _fleet(pg)]
    wait_for(
        lambda: positions != [(u["x"], u["y"]) for u in _fleet(pg)],
        20,
        "the positions to keep changing",
    )
    assert all(u["status"] == "flying" for u in _fleet(pg))
    assert all("min" in u["text"] and "waypoints" in u["text"] for u in _fleet(pg))
    assert page.errors == []


def test_fault_from_page_triggers_a_visible_replan(
    page: Page, tmp_path: Path, missions: list[str], shots: Path
) -> None:
    pg = page.page
    _fly(pg, tmp_path, missions)
    flying = [u for u in _fleet(pg) if u["status"] == "flying"]
    assert flying, f"nobody is flying any more at {pg.inner_text('#m-clock')}"
    k = flying[-1]["uav"]
    pg.click("details.box:has(#events) summary")
    replans = _value(pg, "#m-replans")
    pg.click("#fault-box summary")
    pg.select_option("#fault-kind", "battery_drop")
    pg.select_option("#fault-uav", str(k))
    pg.fill("#fault-amount", "0.3")
    pg.click("#btn-fault")
    wait_for(
        lambda: _value(pg, "#m-replans") > replans,
        20,
        "the replan count to rise",
        lambda: _messages(pg) + pg.evaluate(DEBUG_JS),
    )
    wait_for(
        lambda: f"UAV {k - 1 + SERVER_UAV_BASE} battery drop" in pg.inner_text("#m-reason"),
        20,
        "the replan reason",
        lambda: (
            pg.inner_text("#m-reason")
            + " | events: "
            + pg.inner_text("#events")[:400]
            + pg.evaluate(DEBUG_JS)
        ),
    )
    assert "Fault injected" in _messages(pg)
    wait_for(lambda: "battery_drop" in pg.inner_text("#events"), 20, "the fault event")
    # operator replan through the new endpoint
    replans = _value(pg, "#m-replans")
    pg.click("#btn-replan")
    wait_for(lambda: _value(pg, "#m-replans") > replans, 20, "the operator replan")
    wait_for(lambda: "operator" in pg.inner_text("#m-reason"), 20, "reason operator")
    # a little more history in the charts: 20 more mission seconds
    clock = _clock(pg)
    wait_for(lambda: _clock(pg) >= clock + 20, 20, "20 s more of the mission")
    pg.screenshot(path=str(shots / "c2-page.png"), full_page=True)
    assert page.errors == []


def test_rtl_one_uav_from_page_brings_it_home(
    page: Page, tmp_path: Path, missions: list[str]
) -> None:
    pg = page.page
    _fly(pg, tmp_path, missions)
    flying = [u for u in _fleet(pg) if u["status"] == "flying"]
    assert flying, "nobody is flying any more"
    k = flying[0]["uav"]
    row = f'#fleet .uav[data-uav="{k}"]'
    pg.click(f"{row} .rtl-one")
    assert pg.is_visible("#confirm-dialog")
    assert f"UAV {k}" in pg.inner_text("#confirm-text")
    pg.click("#confirm-no")  # cancel first: nothing happens
    wait_for(lambda: not pg.is_visible("#confirm-dialog"), 20, "the dialog to close")
    clock = _clock(pg)
    wait_for(lambda: _clock(pg) >= clock + 5, 20, "5 s more of the mission")
    assert pg.get_attribute(row, "data-status") == "flying"
    pg.click(f"{row} .rtl-one")
    pg.click("#confirm-yes")
    wait_for(lambda: pg.get_attribute(row, "data-status") in ("rtl", "home"), 20, "RTL")
    wait_for(lambda: pg.get_attribute(row, "data-status") == "home", 60, f"UAV {k} to land")
    assert "landed" in pg.inner_text(f"{row} .status").lower()
    assert "at home" in pg.inner_text(row)
    assert pg.is_disabled(f"{row} .rtl-one")
    assert page.errors == []


def test_download_mission_files(page: Page, tmp_path: Path, missions: list[str]) -> None:
    pg = page.page
    _fly(pg, tmp_path, missions)
    pg.click("details.box:has(#export-form) summary")
    pg.select_option("#export-format", "qgc")
    with pg.expect_download(timeout=20000) as info:
        pg.click("#btn-export")
    download = info.value
    assert download.suggested_filename.endswith("-qgc.zip")
    with zipfile.ZipFile(io.BytesIO(Path(download.path()).read_bytes())) as zf:
        names = zf.namelist()
        assert names and all(n.endswith(".plan") for n in names)
        doc = json.loads(zf.read(names[0]))
    assert doc["fileType"] == "Plan"
    assert page.errors == []


def test_api_errors_are_shown(page: Page, tmp_path: Path, missions: list[str]) -> None:
    """A mission the exact planner cannot take and an export without a frame: the detail shows."""
    pg = page.page
    _create(
        pg,
        tmp_path,
        source="generator",
        planner="p1",
        start=False,
        rows="8",
        cols="8",
        uavs="3",
        bmin="5",
        bmax="6",
    )
    pg.click("#create-submit")
    wait_for(lambda: pg.inner_text("#create-error").strip(), 20, "the create error")
    text = pg.inner_text("#create-error")
    assert "p1" in text and "HTTP 422" in text, text
    assert "Create mission:" in _messages(pg)
    pg.select_option("#c-planner", "gb")
    _submit(pg, missions)
    wait_for(lambda: pg.get_attribute("#m-state", "data-value") == "created", 20, "the new mission")
    pg.click("details.box:has(#export-form) summary")
    with pg.expect_response(lambda r: "/export" in r.url):
        pg.click("#btn-export")
    wait_for(lambda: "no geographic frame" in _messages(pg), 10, "the export error")
    # the two deliberate 4xx responses are the only console errors
    unexpected = [e for e in page.errors if "status of 422" not in e]
    assert unexpected == []
    page.errors.clear()


def test_token_prompt(browser: Any, tmp_path: Path) -> None:
    with serve(tmp_path / "auth.db", "--sim", "2", "--token", TOKEN) as url:
        ctx = browser.new_context(viewport={"width": 1200, "height": 900})
        try:
            pg = ctx.new_page()
            errors: list[str] = []
            pg.on("pageerror", lambda e: errors.append(str(e)))
            pg.goto(url)
            pg.wait_for_selector("#token-dialog[open]", timeout=10000)
            pg.fill("#token-input", "wrong")
            pg.click("#token-submit")
            wait_for(lambda: pg.is_visible("#token-dialog"), 10, "the prompt again")
            wait_for(lambda: "refused" in pg.inner_text("#token-error"), 10, "the refusal")
            pg.fill("#token-input", TOKEN)
            pg.click("#token-submit")
            pg.wait_for_selector("body[data-ready=yes]", timeout=20000)
            assert "demo" in pg.inner_text("#mission-select")
            wait_for(lambda: pg.get_attribute("#conn", "data-state") == "live", 10, "the stream")
            wait_for(lambda: len(_fleet(pg)) == 2, 10, "the fleet")
            assert pg.evaluate("sessionStorage.getItem('swarmsearch-c2-token')") == TOKEN
            assert errors == []
        finally:
            ctx.close()


# -- incident command: plan on the map, found, stale link, alerts, contrast, layout -------------
def _new_page(browser: Any, url: str, width: int = 1440, height: int = 1000) -> Page:
    p = Page.__new__(Page)
    p.ctx = browser.new_context(viewport={"width": width, "height": height}, accept_downloads=True)
    p.page = p.ctx.new_page()
    p.errors = []
    p.page.on("console", lambda m: m.type == "error" and p.errors.append(m.text))
    p.page.on("pageerror", lambda e: p.errors.append(f"pageerror: {e}"))
    p.page.goto(url)
    p.page.wait_for_selector("body[data-ready=yes]", timeout=20000)
    return p


def _px(pg: Any, lat: float, lon: float) -> tuple[float, float]:
    """Page coordinates of a lat/lon on the Leaflet map."""
    x, y = pg.evaluate(
        "([lat, lon]) => { const m = __c2map.map; const p = m.latLngToContainerPoint([lat, lon]);"
        " const r = m.getContainer().getBoundingClientRect();"
        " return [r.left + p.x, r.top + p.y]; }",
        [lat, lon],
    )
    return float(x), float(y)


def _polygon(pg: Any, corners: list[tuple[float, float]]) -> None:
    """Click the corners (lat, lon) of a polygon being drawn, then the first again to close."""
    for lat, lon in [*corners, corners[0]]:
        pg.mouse.click(*_px(pg, lat, lon))
        time.sleep(0.05)  # pacing between clicks, so the drawing tool takes each one


# a search area inside the test area, a hole and a no-fly zone inside it (lat, lon)
PLAN_AREA = [(47.3693, 8.5393), (47.3693, 8.5490), (47.3758, 8.5490), (47.3758, 8.5393)]
PLAN_HOLE = [(47.3705, 8.5405), (47.3705, 8.5430), (47.3720, 8.5430), (47.3720, 8.5405)]
PLAN_ZONE = [(47.3730, 8.5455), (47.3730, 8.5480), (47.3748, 8.5480), (47.3748, 8.5455)]


def _inside(lat: float, lon: float, box: list[tuple[float, float]], margin: float = 0.0) -> bool:
    """In the box grown by ``margin`` degrees (shrunk if negative)."""
    lats = [p[0] for p in box]
    lons = [p[1] for p in box]
    return (
        min(lats) - margin < lat < max(lats) + margin
        and min(lons) - margin < lon < max(lons) + margin
    )


#: Degrees a shape drawn by clicking pixels may be off (a pixel is about 2 m at zoom 16).
CLICK = 5e-5


def test_draw_area_hole_and_zone_then_plan_and_fly(browser: Any, server: str, shots: Path) -> None:
    """Draw on the map (Geoman), preview the plan, check it avoids the hole and zone, fly it."""
    from swarmsearch.geo import to_lonlat
    from swarmsearch.instance import Instance

    p = _new_page(browser, server)
    pg = p.page
    try:
        pg.click("#plan-btn")
        assert pg.is_visible("#plan-panel")
        pg.fill("#p-launch", LAUNCH)
        pg.dispatch_event("#p-launch", "change")  # typed: the map goes there
        pg.click("#p-launch-btn")
        pg.mouse.click(*_px(pg, 47.3683, 8.5380))  # and set by a click on the map
        lat, lon = (float(v) for v in pg.input_value("#p-launch").split(","))
        assert abs(lat - 47.3683) < 1.5e-4 and abs(lon - 8.5380) < 1.5e-4  # a few pixels
        pg.click("#p-draw-area")
        _polygon(pg, PLAN_AREA)
        pg.click("#p-cut")
        _polygon(pg, PLAN_HOLE)
        pg.click("#p-draw-zone")
        _polygon(pg, PLAN_ZONE)
        summary = "#p-summary"
        wait_for(lambda: pg.get_attribute(summary, "data-zones") == "1", 5, "one zone drawn")
        assert pg.get_attribute(summary, "data-areas") == "1"
        assert pg.get_attribute(summary, "data-holes") == "1", pg.inner_text(summary)
        assert "launch set" in pg.inner_text(summary)
        # export, clear, import again: the same drawing (GeoJSON and KML)
        for fmt in ("geojson", "kml"):
            with pg.expect_download() as info:
                pg.click(f"#p-export-{fmt}")
            path = Path(info.value.path())
            saved = path.with_name(f"drawn.{fmt}")
            saved.write_bytes(path.read_bytes())
            if fmt == "geojson":
                doc = json.loads(saved.read_text())
                roles = sorted(f["properties"]["role"] for f in doc["features"])
                assert roles == ["area", "launch", "zone"]
                area = next(f for f in doc["features"] if f["properties"]["role"] == "area")
                assert len(area["geometry"]["coordinates"]) == 2  # outer ring + the hole
            pg.click("#p-clear")
            assert pg.get_attribute(summary, "data-areas") == "0"
            pg.set_input_files("#p-import", str(saved))
            wait_for(lambda: pg.get_attribute(summary, "data-areas") == "1", 5, f"{fmt} import")
            assert pg.get_attribute(summary, "data-holes") == "1"
            assert pg.get_attribute(summary, "data-zones") == "1"
        pg.fill("#p-uavs", "3")
        pg.fill("#p-spacing", "60")
        pg.fill("#p-name", "drawn on the map")
        pg.select_option("#p-planner", "gb")
        pg.click("#p-preview")
        wait_for(lambda: not pg.is_disabled("#p-fly"), 30, "the preview", lambda: _messages(pg))
        wait_for(lambda: pg.get_attribute("#m-state", "data-value") == "created", 10, "created")
        mid = pg.eval_on_selector("#mission-select", "s => s.value")
        inst = httpx.get(f"{server}/api/missions/{mid}/instance").json()
        assert inst["frame"]["exclusions"] is not None
        lonlat = to_lonlat(Instance.from_dict(inst))
        waypoints = [(float(lat), float(lon)) for lon, lat in lonlat[1:]]
        assert len(waypoints) > 20
        in_hole = [w for w in waypoints if _inside(*w, PLAN_HOLE, -CLICK)]
        in_zone = [w for w in waypoints if _inside(*w, PLAN_ZONE, -CLICK)]
        outside = [w for w in waypoints if not _inside(*w, PLAN_AREA, CLICK)]
        assert in_hole == [] and in_zone == [] and outside == [], (in_hole, in_zone, outside)
        pg.screenshot(path=str(shots / "c2-page-plan.png"))
        pg.click("#p-fly")
        pg.click("#confirm-yes")
        wait_for(lambda: pg.get_attribute("#m-state", "data-value") == "running", 10, "flying")
        # the stream may say "running" before the page's own start request has returned
        wait_for(lambda: not pg.is_visible("#plan-panel"), 10, "the plan panel to close")
        wait_for(lambda: len(_fleet(pg)) == 3, 10, "three UAVs")
        assert [u["uav"] for u in _fleet(pg)] == [1, 2, 3]  # people count from 1
        assert p.errors == []
    finally:
        p.close()


def _geo_mission(url: str, start: bool = True, n: int = 3, budget: float = 600.0) -> str:
    body = {
        "geojson": AREA,
        "launch": [47.3688, 8.5388],
        "budgets": [budget] * n,
        "spacing": 90.0,
        "planner": "gb",
        "start": start,
        "name": "incident",
    }
    r = httpx.post(f"{url}/api/missions", json=body, headers=CSRF, timeout=30)
    assert r.status_code == 201, r.text
    return str(r.json()["mission"])


#: The route polylines the map draws, by layer key (0, 1, ... in flight; plan0, plan1, ...
#: for the planned routes of a mission not flying yet): [lon, lat] points in order.
DRAWN_JS = """() => Object.fromEntries([...__c2map.uavLayers.entries()].filter(([, e]) => e.route)
  .map(([k, e]) => [String(k), e.route.getLatLngs().map((p) => [p.lng, p.lat])]))"""


def _zone_mission(server: str, missions: list[str], name: str) -> tuple[dict, Any, Any, Any]:
    """A 2-UAV GB mission round ``ZONE``: the creation's answer, its instance, its frame and
    the zone's keep-out in the frame's metres (the margin, less what rounding may take)."""
    import shapely
    from shapely.geometry import shape

    from swarmsearch import geo
    from swarmsearch.instance import Instance

    body = {"geojson": AREA, "launch": [47.3688, 8.5388], "budgets": [1500.0] * 2}
    body |= {"spacing": 90.0, "planner": "gb", "exclusions": ZONE, "name": name}
    r = httpx.post(f"{server}/api/missions", json=body, headers=CSRF, timeout=30)
    assert r.status_code == 201, r.text
    mid = r.json()["mission"]
    missions.append(mid)
    inst = Instance.from_dict(httpx.get(f"{server}/api/missions/{mid}/instance").json())
    frame = geo.frame_of(inst)
    keep_out = shapely.transform(shape(ZONE), frame.from_lonlat).buffer(geo.ZONE_MARGIN - 0.5)
    return r.json(), inst, frame, keep_out


def test_routes_are_drawn_round_a_no_fly_zone(
    browser: Any, server: str, missions: list[str], shots: Path
) -> None:
    """The map draws each route as flown: the server's via-points round the zone between
    the waypoints, planned (before the start) and what is left of it in flight."""
    import numpy as np
    from shapely.geometry import LineString

    created, _, frame, keep_out = _zone_mission(server, missions, "zone")
    mid = created["mission"]
    vias = [p for u in created["uavs"] for v in u["vias"].values() for p in v]
    assert vias, "no leg detours round the zone: the test checks nothing"

    def drawn(prefix: str) -> dict[str, list[list[float]]]:
        lines = pg.evaluate(DRAWN_JS)
        return {k: v for k, v in lines.items() if k.startswith(prefix) and len(v) > 1}

    def clear_of_zone(lines: dict[str, list[list[float]]]) -> None:
        for k, pts in lines.items():
            line = LineString(frame.from_lonlat(np.array(pts)))
            assert line.intersection(keep_out).length == 0.0, (k, pts)

    p = _new_page(browser, f"{server}/#m={mid}")
    pg = p.page
    try:
        wait_for(lambda: pg.get_attribute("#m-state", "data-value") == "created", 20, "created")
        planned = wait_for(lambda: len(drawn("plan")) == 2 and drawn("plan"), 10, "two routes")
        points = [tuple(q) for pts in planned.values() for q in pts]
        missing = [v for v in vias if not any(np.allclose(v, q, atol=1e-9) for q in points)]
        assert missing == [], missing
        plan = httpx.get(f"{server}/api/missions/{mid}/plans/1").json()
        n_nodes = sum(len(rt) + 1 for rt in plan["routes"].values())  # and each start
        assert len(points) == n_nodes + len(vias)  # via-points are plain points in the line
        clear_of_zone(planned)
        pg.screenshot(path=str(shots / "c2-page-zone.png"))
        pg.click("#btn-start")
        wait_for(lambda: pg.get_attribute("#m-state", "data-value") == "running", 20, "running")
        flying = wait_for(lambda: len(drawn("")) == 2 and drawn(""), 20, "two routes in flight")
        assert not any(k.startswith("plan") for k in flying)
        for _ in range(3):  # the routes left, as the UAVs fly on
            clock = _clock(pg)
            wait_for(lambda c=clock: _clock(pg) > c + 20, 20, "the mission to fly on")
            clear_of_zone(drawn(""))
        assert p.errors == []
    finally:
        p.close()


def test_wind_set_from_the_page_replans_and_is_shown(
    browser: Any, server: str, missions: list[str], shots: Path
) -> None:
    """The wind form: bad values are refused in the page (nothing sent), a wind too close
    to the airspeed is refused by the server (its reason shown), a good one is planned
    with (a replan for it), shown in the wind panel and by the arrow on the map."""
    # the simulator flies in a 4 m/s west wind: the estimate from telemetry agrees with the
    # one set below (within 1 m/s), so it does not replace it while the test looks
    body = {"geojson": AREA, "launch": [47.3688, 8.5388], "budgets": [1800.0] * 2}
    body |= {"spacing": 90.0, "planner": "gb", "start": True, "name": "wind"}
    body |= {"sim": {"wind": [4.0, 0.0], "noise": 0.0, "variability": 0.0}}
    r = httpx.post(f"{server}/api/missions", json=body, headers=CSRF, timeout=30)
    assert r.status_code == 201, r.text
    mid = r.json()["mission"]
    missions.append(mid)
    p = _new_page(browser, f"{server}/#m={mid}")
    pg = p.page
    sent: list[str] = []
    pg.on("request", lambda req: req.url.endswith("/wind") and sent.append(req.method))
    try:
        wait_for(lambda: pg.get_attribute("#m-state", "data-value") == "running", 20, "running")
        wait_for(lambda: pg.get_attribute("#conn", "data-state") == "live", 20, "live")
        pg.click("#wind-box > summary")
        assert pg.get_attribute("#map-wind", "data-speed") is not None
        # the form starts from the wind planned with (which telemetry may move meanwhile)
        wait_for(lambda: pg.input_value("#wind-speed") != "", 5, "the form filled in")
        assert 0 <= float(pg.input_value("#wind-speed")) < 10
        assert 0 <= float(pg.input_value("#wind-from")) <= 360
        for speed, origin, why in [("-1", "90", "speed"), ("3", "361", "0 to 360"), ("", "9", "")]:
            pg.fill("#wind-speed", speed)
            pg.fill("#wind-from", origin)
            pg.click("#btn-wind")
            assert why in pg.inner_text("#wind-error") and pg.inner_text("#wind-error")
        assert sent == []
        pg.fill("#wind-speed", "9.8")  # the UAVs fly at 10 m/s
        pg.fill("#wind-from", "90")
        pg.click("#btn-wind")
        wait_for(lambda: "too close" in pg.inner_text("#wind-error"), 10, "the server's refusal")
        assert sent == ["POST"] and "slowest airspeed" in pg.inner_text("#wind-error")
        replans = _value(pg, "#m-replans")
        pg.fill("#wind-speed", "4")
        pg.fill("#wind-from", "275")
        pg.click("#btn-wind")
        wait_for(
            lambda: pg.evaluate(
                "__c2.state.wind_source === 'operator' && __c2.state.wind_speed === 4"
                " && __c2.state.wind_from === 275"
            ),
            10,
            "the state to say the operator's wind",
            lambda: str(pg.evaluate("[__c2.state.wind_speed, __c2.state.wind_from]")),
        )
        assert pg.inner_text("#wind-error") == "" and sent == ["POST", "POST"]
        text = pg.inner_text("#wind-text")
        assert "4.0 m/s from 275°" in text and "set by the operator" in text, text
        assert pg.get_attribute("#map-wind", "data-speed") == "4"
        assert pg.get_attribute("#map-wind", "data-from") == "275"
        assert "4.0 m/s 275°" in pg.inner_text("#map-wind")
        pg.screenshot(path=str(shots / "c2-page-wind.png"))
        wait_for(
            lambda: pg.evaluate(
                "[...__c2.plans.values()]"
                ".some((p) => p.reason.includes('wind set by the operator'))"
            ),
            20,
            "the replan for the wind",
        )
        assert _value(pg, "#m-replans") > replans
        said = "wind set by the operator: 4.0 m/s from 275 deg"
        wait_for(
            lambda: any(
                said in t
                for t in pg.eval_on_selector_all(
                    "#events li[data-kind=wind]", "ls => ls.map((l) => l.textContent)"
                )
            ),
            10,
            "the wind event in the event list",
        )
        # the deliberate 422 (the wind too strong) is the only console error
        assert [e for e in p.errors if "status of 422" not in e] == []
        assert len(p.errors) == 1, p.errors
    finally:
        p.close()


def _open_alerts(pg: Any) -> list[dict[str, str]]:
    return list(
        pg.eval_on_selector_all(
            "#alerts .alert",
            "as => as.map(a => ({key: a.dataset.key, sev: a.dataset.sev, text: a.innerText}))",
        )
    )


def test_mark_target_send_a_uav_and_acknowledge(browser: Any, tmp_path: Path, shots: Path) -> None:
    """Found: mark on the map, the sighting is saved and shown, a UAV loiters over it; a
    critical alert is acknowledged with a name and the server records it."""
    with serve(tmp_path / "found.db", "--sim", "0") as url:
        # batteries big enough that the UAV sent to the target is not called home by its
        # battery before it gets there, however long the page takes to be driven
        mid = _geo_mission(url, budget=1800.0)
        p = _new_page(browser, f"{url}/#m={mid}")
        pg = p.page
        try:
            wait_for(lambda: pg.get_attribute("#conn", "data-state") == "live", 10, "live")
            wait_for(lambda: all(u["status"] == "flying" for u in _fleet(pg)), 10, "flying")
            pg.click("#btn-mark")
            assert pg.get_attribute("#btn-mark", "aria-pressed") == "true"
            pg.mouse.click(*_px(pg, 47.3740, 8.5470))
            pg.wait_for_selector("#sight-dialog[open]")
            pos = pg.input_value("#sight-pos")
            lat, lon = (float(v) for v in pos.split(","))
            assert abs(lat - 47.3740) < 2e-4 and abs(lon - 8.5470) < 2e-4
            assert "MGRS 32T" in pg.inner_text("#sight-grid")
            pg.fill("#sight-note", "person in red jacket")
            pg.fill("#sight-photo", "uav2/img_0042.jpg")
            pg.click("#sight-save")
            pg.wait_for_selector("#sight-dialog", state="hidden")
            wait_for(lambda: pg.query_selector(".target-mk") is not None, 5, "the target marker")
            assert "TARGET 1" in pg.inner_text("#sightings")
            assert "red jacket" in pg.inner_text("#sightings")
            saved = httpx.get(f"{url}/api/missions/{mid}/sightings").json()
            assert len(saved) == 1 and saved[0]["photo"] == "uav2/img_0042.jpg"
            wait_for(
                lambda: "sighting" in pg.text_content("#events"),
                5,
                "the event",
                lambda: pg.text_content("#events")[:300] + str(p.errors),
            )
            wait_for(
                lambda: any(
                    a["sev"] == "critical" and "TARGET" in a["text"] for a in _open_alerts(pg)
                ),
                5,
                "a critical TARGET FOUND alert",
            )
            # send the nearest UAV: it flies to the target and the others replan
            send = "#sightings .sighting .btn[data-act=send]"
            assert pg.inner_text(send).startswith("Send UAV ")
            pg.click(send)
            # the nearest UAV may change while the page is driven: the UAV sent is the one
            # the confirmation names
            pg.wait_for_selector("#confirm-dialog[open]")
            k = int(pg.inner_text("#confirm-yes").split("UAV ")[1])
            pg.click("#confirm-yes")
            row = f'#fleet .uav[data-uav="{k}"]'
            wait_for(
                lambda: pg.get_attribute(row, "data-loiter") == "yes",
                10,
                "the loiter",
                lambda: (
                    _messages(pg)
                    + str(p.errors)
                    + pg.inner_text("#fleet")
                    + pg.text_content("#events")[:500]
                ),
            )
            wait_for(
                lambda: "over target" in pg.inner_text(f"{row} .status").lower(),
                30,
                "over it",
                lambda: pg.inner_text("#fleet") + " | " + pg.text_content("#events")[-600:],
            )
            u = httpx.get(f"{url}/api/missions/{mid}").json()["uavs"][k - 1]
            assert (
                u["status"] == "holding"
                and abs(u["lat"] - lat) < 6e-4
                and abs(u["lon"] - lon) < 9e-4
            )
            pg.screenshot(path=str(shots / "c2-page-target.png"))
            # acknowledge the critical alert: first without a name (refused), then with one
            target = next(a for a in _open_alerts(pg) if "TARGET" in a["text"])
            ack = f'#alerts .alert[data-key="{target["key"]}"] .ack'
            pg.fill("#operator", "")
            pg.click(ack)
            wait_for(lambda: "Operator" in _messages(pg), 5, "the name prompt")
            assert any(a["key"] == target["key"] for a in _open_alerts(pg))
            pg.fill("#operator", "IC Keller")
            pg.dispatch_event("#operator", "change")
            pg.click(ack)
            wait_for(lambda: all(a["key"] != target["key"] for a in _open_alerts(pg)), 5, "closed")
            acks = httpx.get(f"{url}/api/missions/{mid}/alerts/acks").json()
            assert [(a["key"], a["who"]) for a in acks] == [(target["key"], "IC Keller")]
            wait_for(lambda: "IC Keller" in pg.text_content("#events"), 5, "the ack in the log")
            # a lost UAV is critical too and stays until acknowledged
            other = next(x["uav"] for x in _fleet(pg) if x["uav"] != k and x["status"] == "flying")
            fault = {"kind": "lost", "uav": other - 1 + SERVER_UAV_BASE}
            assert httpx.post(
                f"{url}/api/missions/{mid}/faults", json=fault, headers=CSRF
            ).is_success
            wait_for(
                lambda: any(
                    "lost" in a["text"] and a["sev"] == "critical" for a in _open_alerts(pg)
                ),
                15,
                "the lost alert",
            )
            wait_for(
                lambda: pg.get_attribute(f'#fleet .uav[data-uav="{other}"]', "data-stale") == "yes",
                5,
                "grey",
            )
            assert p.errors == []
        finally:
            p.close()


def test_server_killed_page_goes_stale_then_recovers(
    browser: Any, tmp_path: Path, shots: Path
) -> None:
    """Kill the server: banner, grey UAVs, commands disabled; restart it: resync, banner gone."""
    db = tmp_path / "stale.db"
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    with c2support.serve(db, port, "--speedup", SPEEDUP, "--sim", "2"):
        p = _new_page(browser, url)
        pg = p.page
        wait_for(lambda: pg.get_attribute("#conn", "data-state") == "live", 10, "live")
        wait_for(lambda: not pg.is_disabled("#btn-pause"), 10, "commands enabled")
        assert pg.is_hidden("#stale-banner")
        events_before = int(pg.inner_text("#events-count"))
    try:
        # the server is gone
        wait_for(lambda: pg.is_visible("#stale-banner"), 10, "the stale banner")
        assert "NO LIVE DATA" in pg.inner_text("#stale-banner")
        assert pg.get_attribute("body", "data-stale") == "yes"
        for button in ("#btn-pause", "#btn-rtl-all", "#btn-abort", "#btn-replan", "#btn-mark"):
            assert pg.is_disabled(button), button
        assert all(r["status"] != "lost" for r in _fleet(pg))
        greys = pg.eval_on_selector_all("#fleet .uav", "rs => rs.map(r => r.dataset.stale)")
        assert greys and all(g == "yes" for g in greys)
        assert pg.eval_on_selector_all(
            ".uav-mk", "ms => ms.every(m => m.classList.contains('stale'))"
        )
        assert any("Link" in a["text"] and a["sev"] == "critical" for a in _open_alerts(pg))
        clock_then = pg.inner_text("#m-clock")
        time.sleep(1.0)  # a second with no data: the clock must not move
        assert pg.inner_text("#m-clock") == clock_then  # nothing pretends to move
        pg.screenshot(path=str(shots / "c2-page-stale.png"))
        with c2support.serve(db, port, "--speedup", SPEEDUP, "--sim", "2"):
            wait_for(lambda: pg.is_hidden("#stale-banner"), 20, "the banner to clear")
            wait_for(lambda: int(pg.get_attribute("body", "data-resyncs") or 0) >= 1, 10, "resync")
            assert pg.get_attribute("body", "data-stale") == "no"
            wait_for(lambda: not pg.is_disabled("#btn-pause"), 10, "commands enabled again")
            wait_for(lambda: pg.inner_text("#m-clock") != clock_then, 10, "the clock to move")
            greys = pg.eval_on_selector_all("#fleet .uav", "rs => rs.map(r => r.dataset.stale)")
            wait_for(
                lambda: all(
                    g == "no"
                    for g in pg.eval_on_selector_all(
                        "#fleet .uav", "rs => rs.map(r => r.dataset.stale)"
                    )
                ),
                10,
                "live rows",
            )
            # the events of the restart (replan "server restarted" is a plan, the restart
            # log may add events): the page has every event the server has
            server_events = httpx.get(f"{url}/api/missions/{pg.evaluate('__c2.mid')}/events").json()
            wait_for(
                lambda: int(pg.inner_text("#events-count")) == len(server_events) >= events_before,
                10,
                "the events since the last one",
            )
            link = [a for a in _open_alerts(pg) if "Link" in a["text"]]
            assert link and "cleared" in link[0]["text"]  # critical: stays until acknowledged
        unexpected = [
            e
            for e in p.errors
            if "ERR_CONNECTION_REFUSED" not in e and "WebSocket connection" not in e
        ]
        assert unexpected == []
    finally:
        p.close()


#: Luminance contrast of the label against the (composited) background of an element.
CONTRAST_JS = """
el => {
  const rgba = (s) => {
    const m = s.match(/[\\d.]+/g).map(Number);
    return [m[0], m[1], m[2], m.length > 3 ? m[3] : 1];
  };
  const lum = (c) => {
    const f = (v) => (v /= 255) <= 0.03928 ? v / 12.92 : ((v + 0.055) / 1.055) ** 2.4;
    return 0.2126 * f(c[0]) + 0.7152 * f(c[1]) + 0.0722 * f(c[2]);
  };
  const over = (top, a, under) => [0, 1, 2].map((i) => top[i] * a + under[i] * (1 - a));
  const behind = (start) => {
    const layers = [];
    for (let e = start; e; e = e.parentElement) {
      const c = rgba(getComputedStyle(e).backgroundColor);
      if (c[3] > 0) layers.push(c);
      if (c[3] >= 1) break;
    }
    let bg = [255, 255, 255];
    layers.reverse().forEach((c) => { bg = over(c, c[3], bg); });
    return bg;
  };
  const st = getComputedStyle(el);
  const page = behind(el.parentElement);
  const own = rgba(st.backgroundColor);
  const bg0 = over(own, own[3], page);
  const fg = rgba(st.color);
  const ink0 = over(fg, fg[3], bg0);
  const op = Number(st.opacity);
  const [x, y] = [lum(over(ink0, op, page)), lum(over(bg0, op, page))].sort((p, q) => q - p);
  return (x + 0.05) / (y + 0.05);
}
"""


@pytest.mark.parametrize(("width", "height"), [(1024, 700), (1920, 1080)])
def test_layout_and_button_contrast_in_every_state(
    browser: Any, tmp_path: Path, shots: Path, width: int, height: int
) -> None:
    """Map and fleet side by side; every button keeps 4.5:1 normal, hovered, focused, disabled."""
    with serve(tmp_path / "wall.db", "--sim", "3") as url:
        p = _new_page(browser, url, width, height)
        pg = p.page
        try:
            wait_for(lambda: len(_fleet(pg)) == 3, 10, "the fleet")
            wait_for(lambda: pg.get_attribute("#conn", "data-state") == "live", 10, "live")
            m = pg.locator("#map").bounding_box()
            f = pg.locator("#fleet .uav").first.bounding_box()
            assert m and f
            assert m["width"] >= 0.45 * width and m["height"] >= 0.5 * height, m
            assert m["x"] + m["width"] <= f["x"], "the fleet panel is beside the map"
            for box in (m, f):
                assert box["y"] >= 0 and box["y"] + min(box["height"], 40) <= height
            assert pg.evaluate("document.scrollingElement.scrollHeight") <= height + 1
            pg.screenshot(path=str(shots / f"c2-page-{width}x{height}.png"))
            pg.click("#wind-box > summary")  # its Set wind button is checked too
            for label in ("#wind-text", "#map-wind"):
                assert float(pg.locator(label).evaluate(CONTRAST_JS)) >= 4.5, label
            buttons = pg.locator("button.btn:visible")
            n = buttons.count()
            assert n >= 8
            worst: list[tuple[float, str, str]] = []
            for i in range(n):
                b = buttons.nth(i)
                name = b.inner_text().strip() or (b.get_attribute("id") or "?")
                states = [("normal", None)]
                if not b.is_disabled():
                    states += [("hover", b.hover), ("focus", b.focus)]
                else:
                    states += [("disabled hover", lambda b=b: b.hover(force=True))]
                for state, act in states:
                    if act is not None:
                        act()
                    ratio = float(b.evaluate(CONTRAST_JS))
                    worst.append((ratio, name, state))
                pg.mouse.move(0, 0)
            worst.sort()
            assert worst[0][0] >= 4.5, worst[:5]
            assert p.errors == []
        finally:
            p.close()


def _tiny_mbtiles(path: Path) -> Path:
    """Raster tiles (solid PNGs) at zoom 13..17 over the test area."""
    import math
    import sqlite3

    from PIL import Image

    def tile(lat: float, lon: float, z: int) -> tuple[int, int]:
        n = 2**z
        x = int((lon + 180) / 360 * n)
        r = math.radians(lat)
        y = int((1 - math.log(math.tan(r) + 1 / math.cos(r)) / math.pi) / 2 * n)
        return x, y

    buf = io.BytesIO()
    Image.new("RGB", (256, 256), (222, 235, 200)).save(buf, format="PNG")
    data = buf.getvalue()
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE metadata (name TEXT, value TEXT)")
    db.execute(
        "CREATE TABLE tiles (zoom_level INTEGER, tile_column INTEGER, tile_row INTEGER,"
        " tile_data BLOB)"
    )
    db.executemany(
        "INSERT INTO metadata VALUES (?, ?)",
        [("name", "test meadow"), ("format", "png"), ("bounds", "8.52,47.36,8.56,47.385")],
    )
    for z in range(13, 18):
        x0, y0 = tile(47.385, 8.52, z)
        x1, y1 = tile(47.36, 8.56, z)
        for x in range(x0, x1 + 1):
            for y in range(y0, y1 + 1):
                db.execute("INSERT INTO tiles VALUES (?, ?, ?, ?)", (z, x, 2**z - 1 - y, data))
    db.commit()
    db.close()
    return path


def test_offline_basemap_and_cursor_coordinates(browser: Any, tmp_path: Path) -> None:
    """serve --basemap FILE.mbtiles: the map draws its tiles; the cursor shows lat/lon and MGRS."""
    tiles = _tiny_mbtiles(tmp_path / "meadow.mbtiles")
    with serve(tmp_path / "tiles.db", "--sim", "0", "--basemap", str(tiles)) as url:
        mid = _geo_mission(url, start=False)
        p = _new_page(browser, f"{url}/#m={mid}")
        pg = p.page
        try:
            assert pg.get_attribute("#map", "data-base") == "offline"
            wait_for(
                lambda: (
                    pg.eval_on_selector_all(
                        "img.leaflet-tile",
                        "ts => ts.filter(t => t.src.includes('/tiles/') && t.complete"
                        " && t.naturalWidth === 256).length",
                    )
                    > 0
                ),
                10,
                "offline tiles drawn",
            )
            pg.mouse.move(*_px(pg, 47.3725, 8.5440))
            text = pg.inner_text("#map-cursor")
            assert "47.372" in text and "8.54" in text and "MGRS 32T" in text, text
            assert "m E" in text and "m N" in text  # and metres from launch
            assert p.errors == []
        finally:
            p.close()


def test_event_history_pages_back_to_the_beginning(browser: Any, tmp_path: Path) -> None:
    """More events than one page (1000): the page lists every one, the first included."""
    from sqlalchemy import create_engine, insert

    from swarmsearch.c2.store import EventRow

    db = tmp_path / "history.db"
    with serve(db, "--sim", "0") as url:
        mid = _geo_mission(url, start=False, n=2)
    # 1105 more events written straight into the stopped server's database, in one
    # transaction (through the API each is a mission save: half a minute)
    engine = create_engine(f"sqlite:///{db}")
    rows = [
        {"mission_id": mid, "clock": 0.0, "kind": "info", "uav": None, "level": "info"}
        | {"message": f"note {i}", "created_at": 1.7e9 + i}
        for i in range(1105)
    ]
    with engine.begin() as conn:
        conn.execute(insert(EventRow), rows)
    engine.dispose()
    with serve(db, "--sim", "0") as url:
        with httpx.Client(base_url=url, headers=CSRF, timeout=10) as c:
            events = c.get(f"/api/missions/{mid}/events?limit=10000").json()
        assert len(events) > 1100
        p = _new_page(browser, f"{url}/#m={mid}")
        pg = p.page
        try:
            wait_for(lambda: int(pg.inner_text("#events-count")) == len(events), 15, "all events")
            first = pg.eval_on_selector("#events li:last-child", "li => li.textContent")
            assert events[0]["message"] in first
            assert p.errors == []
        finally:
            p.close()


def test_battery_thresholds_raise_critical_and_warning_alerts(browser: Any, tmp_path: Path) -> None:
    """Thresholds are settings: a margin over the time home above the flight left is
    critical for every flying UAV; a warning level above the battery warns."""
    with serve(tmp_path / "battery.db", "--sim", "2") as url:
        p = _new_page(browser, url)
        pg = p.page
        try:
            wait_for(lambda: all(u["status"] == "flying" for u in _fleet(pg)), 10, "flying")
            assert not any("battery" in a["text"] for a in _open_alerts(pg))
            pg.check("#sound")  # a click: browsers allow sound after one
            beeps = pg.evaluate("__c2alerts.beeps || 0")
            assert beeps >= 1  # the test tone when it is switched on
            pg.click("details.box:has(#set-margin) summary")
            pg.fill("#set-margin", "3600")
            pg.dispatch_event("#set-margin", "change")
            wait_for(
                lambda: (
                    sum(
                        a["sev"] == "critical" and "time home + margin" in a["text"]
                        for a in _open_alerts(pg)
                    )
                    == 2
                ),
                5,
                "a critical battery alert per flying UAV",
            )
            assert pg.evaluate("__c2alerts.beeps") >= beeps + 2  # one per new critical alert
            pg.fill("#set-batwarn", "99")
            pg.dispatch_event("#set-batwarn", "change")
            wait_for(
                lambda: sum(a["sev"] == "warning" for a in _open_alerts(pg)) == 2, 5, "warnings"
            )
            pg.fill("#set-batwarn", "500")  # out of range: refused, the old value kept
            pg.dispatch_event("#set-batwarn", "change")
            assert pg.input_value("#set-batwarn") == "99"
            assert "Battery warning" in _messages(pg)
            stored = pg.evaluate("JSON.parse(localStorage.getItem('swarmsearch-c2-settings'))")
            assert stored["marginS"] == 3600 and stored["batteryWarn"] == 99
            assert p.errors == []
        finally:
            p.close()


def test_a_route_whose_plan_is_not_loaded_is_drawn_to_its_next_waypoint_only(
    browser: Any, server: str, missions: list[str]
) -> None:
    """Until the page has the plan a UAV's route comes from (``route_plan``), it draws the
    leg flown now and nothing more: drawing the rest of an older plan drew legs not flown,
    with the via-points of others, across a no-fly zone (seen under load)."""
    import numpy as np
    from shapely.geometry import LineString

    from swarmsearch import geo

    created, inst, frame, keep_out = _zone_mission(server, missions, "zone-late")
    mid = created["mission"]
    p = _new_page(browser, f"{server}/#m={mid}")
    pg = p.page
    # plans after the first never arrive: the page keeps drawing from what it has
    pg.route(
        "**/plans**",
        lambda rt: rt.continue_() if rt.request.url.endswith("/plans/1") else rt.abort(),
    )
    snapshot = (
        "() => ({drawn: (" + DRAWN_JS + ")(), uavs: __c2.state ? __c2.state.uavs : [],"
        " loaded: [...__c2.plans.keys()]})"
    )
    try:
        wait_for(lambda: pg.get_attribute("#m-state", "data-value") == "created", 20, "created")
        pg.click("#btn-start")
        wait_for(lambda: pg.get_attribute("#m-state", "data-value") == "running", 20, "running")
        r = httpx.post(f"{server}/api/missions/{mid}/replan", headers=CSRF, timeout=30)
        assert r.status_code == 200, r.text
        late = 0
        for _ in range(3):
            clock = _clock(pg)
            wait_for(lambda c=clock: _clock(pg) > c + 10, 20, "the mission to fly on")
            got = pg.evaluate(snapshot)
            assert got["loaded"] == [1]
            for u in got["uavs"]:
                line = got["drawn"].get(str(u["uav"]))
                if line is None or u["status"] != "flying" or u["route_plan"] == 1:
                    continue
                late += 1
                vias = u.get("vias", {}).get("0", [])
                assert len(line) == 2 + len(vias), (u, line)  # where it is, round the zone, next
                xy = LineString(frame.from_lonlat(np.array(line)))
                assert xy.intersection(keep_out).length == 0.0, (u, line)
                end = geo.to_lonlat(inst, [u["next"]])[0]
                assert np.allclose(line[-1], end, atol=1e-6), (line[-1], end)
        assert late, "no UAV flew a route of a plan the page did not have: nothing checked"
        assert p.errors == [] or all("plans" in e or "Failed to load" in e for e in p.errors)
    finally:
        p.close()
