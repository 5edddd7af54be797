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

import pytest

import c2support
from c2support import AREA, free_port, wait_for

CHROMIUM = "/usr/bin/chromium"
if not os.path.exists(CHROMIUM):
    pytest.skip(f"{CHROMIUM} is missing (apt-get install chromium)", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
httpx = pytest.importorskip("httpx")
pytest.importorskip("uvicorn")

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
#: How the server's own messages count UAVs (this server: from 0; the page always from 1).
SERVER_UAV_BASE = 0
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


@pytest.fixture(scope="module")
def page(browser: Any, server: str) -> Iterator[Page]:
    p = Page(browser, server)
    try:
        yield p
    finally:
        p.close()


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


# -- the tests, in order: they share one server, one page and one flying mission --------------
MISSION: dict[str, Any] = {}


def test_page_loads_without_console_errors(page: Page, tmp_path: Path, shots: Path) -> None:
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


def test_mission_from_page_flies(page: Page, tmp_path: Path) -> None:
    pg = page.page
    _create(pg, tmp_path, **AREA_FORM, spacing="80", bmin="8", bmax="10")
    pg.click("#create-submit")
    pg.wait_for_selector("#create-dialog", state="hidden", timeout=20000)
    wait_for(lambda: len(_fleet(pg)) == 4, 10, "four UAVs in the fleet panel")
    assert pg.get_attribute("#m-state", "data-value") == "created"
    assert "created" in _messages(pg)
    MISSION["id"] = pg.eval_on_selector("#mission-select", "s => s.value")
    before = {u["uav"]: (u["x"], u["y"]) for u in _fleet(pg)}
    cov0 = _value(pg, "#m-coverage")
    pg.click("#btn-start")
    wait_for(lambda: pg.get_attribute("#m-state", "data-value") == "running", 10, "running")
    wait_for(lambda: pg.get_attribute("#conn", "data-state") == "live", 10, "a live stream")

    def moved() -> bool:
        now = _fleet(pg)
        return all(
            abs(u["x"] - before[u["uav"]][0]) + abs(u["y"] - before[u["uav"]][1]) > 20 for u in now
        )

    wait_for(moved, 15, "every UAV to move")
    wait_for(lambda: _value(pg, "#m-coverage") > cov0 + 0.05, 20, "coverage to rise")
    positions = [(u["x"], u["y"]) for u in _fleet(pg)]
    time.sleep(0.6)
    assert positions != [(u["x"], u["y"]) for u in _fleet(pg)], "positions stopped changing"
    assert all(u["status"] == "flying" for u in _fleet(pg))
    assert all("min" in u["text"] and "waypoints" in u["text"] for u in _fleet(pg))
    assert page.errors == []


def test_fault_from_page_triggers_a_visible_replan(page: Page, shots: Path) -> None:
    pg = page.page
    if "id" not in MISSION:
        pytest.skip("no flying mission")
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
    wait_for(lambda: _value(pg, "#m-replans") > replans, 15, "the replan count to rise")
    wait_for(
        lambda: f"UAV {k - 1 + SERVER_UAV_BASE} battery drop" in pg.inner_text("#m-reason"),
        10,
        "the replan reason",
        lambda: (
            pg.inner_text("#m-reason")
            + " | events: "
            + pg.inner_text("#events")[:400]
            + pg.evaluate(DEBUG_JS)
        ),
    )
    assert "Fault injected" in _messages(pg)
    wait_for(lambda: "battery_drop" in pg.inner_text("#events"), 5, "the fault event")
    # operator replan through the new endpoint
    replans = _value(pg, "#m-replans")
    pg.click("#btn-replan")
    wait_for(lambda: _value(pg, "#m-replans") > replans, 10, "the operator replan")
    wait_for(lambda: "operator" in pg.inner_text("#m-reason"), 10, "reason operator")
    time.sleep(1.0)  # a little more history in the charts
    pg.screenshot(path=str(shots / "c2-page.png"), full_page=True)
    assert page.errors == []


def test_rtl_one_uav_from_page_brings_it_home(page: Page) -> None:
    pg = page.page
    if "id" not in MISSION:
        pytest.skip("no flying mission")
    flying = [u for u in _fleet(pg) if u["status"] == "flying"]
    assert flying, "nobody is flying any more"
    k = flying[0]["uav"]
    row = f'#fleet .uav[data-uav="{k}"]'
    pg.click(f"{row} .rtl-one")
    assert pg.is_visible("#confirm-dialog")
    assert f"UAV {k}" in pg.inner_text("#confirm-text")
    pg.click("#confirm-no")  # cancel first: nothing happens
    time.sleep(0.3)
    assert pg.get_attribute(row, "data-status") == "flying"
    pg.click(f"{row} .rtl-one")
    pg.click("#confirm-yes")
    wait_for(lambda: pg.get_attribute(row, "data-status") in ("rtl", "home"), 5, "RTL")
    wait_for(lambda: pg.get_attribute(row, "data-status") == "home", 30, f"UAV {k} to land")
    assert "landed" in pg.inner_text(f"{row} .status").lower()
    assert "at home" in pg.inner_text(row)
    assert pg.is_disabled(f"{row} .rtl-one")
    assert page.errors == []


def test_download_mission_files(page: Page) -> None:
    pg = page.page
    if "id" not in MISSION:
        pytest.skip("no mission")
    pg.click("details.box:has(#export-form) summary")
    pg.select_option("#export-format", "qgc")
    with pg.expect_download(timeout=15000) as info:
        pg.click("#btn-export")
    download = info.value
    assert download.suggested_filename.endswith("-qgc.zip")
    with zipfile.ZipFile(io.BytesIO(Path(download.path()).read_bytes())) as zf:
        names = zf.namelist()
        assert names and all(n.endswith(".plan") for n in names)
        doc = json.loads(zf.read(names[0]))
    assert doc["fileType"] == "Plan"
    assert page.errors == []


def test_api_errors_are_shown(page: Page, tmp_path: Path) -> None:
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
    pg.click("#create-submit")
    pg.wait_for_selector("#create-dialog", state="hidden", timeout=20000)
    wait_for(lambda: pg.get_attribute("#m-state", "data-value") == "created", 10, "the new mission")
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
