"""The MAVLink fleet against an autopilot that behaves like ArduPilot (``ardupilot_peer``).

The peer streams nothing until asked, refuses with a ``STATUSTEXT`` reason, keeps its
mission index on re-upload, holds its home as item 0, answers
``TOO_MANY_MISSION_ITEMS`` in its first second and flies its mission for real (so
``MISSION_ITEM_REACHED`` and positions come from an actual track). Every test waits on
conditions; the 30 s bounds are failure guards only.

With ``SWARMSEARCH_TEST_ARDUPILOT=/path/to/arducopter`` (an ArduPilot SITL binary, and
optionally ``SWARMSEARCH_TEST_ARDUPILOT_DEFAULTS=/path/to/copter.parm``) the last test
flies a mission on the real firmware.
"""

from __future__ import annotations

import math
import os
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import swarmsearch
from ardupilot_peer import AUTO, ArduCopterPeer
from c2support import CSRF, free_port, free_udp_port, wait_for
from c2support import MAVLINK_AREA as AREA
from c2support import MAVLINK_LAUNCH as LAUNCH
from swarmsearch import geo
from swarmsearch.c2.fleet import make_fleet, restore_fleet
from swarmsearch.c2.mission import MissionEngine
from swarmsearch.instance import Instance

mavsdk = pytest.importorskip("mavsdk")
try:
    from swarmsearch.c2.mavlink_fleet import MavlinkFleet
    from swarmsearch.vehicles.mavsdk_link import STREAMS, _mavsdk

    _mavsdk()
except Exception as err:  # the native library cannot load on this machine
    if os.environ.get("CI") == "true":
        raise
    pytest.skip(f"MAVSDK cannot run here: {err}", allow_module_level=True)

mavsdk.log_subscribe(lambda *_: True)

GUARD = 30.0  # s: failure guard of every wait


def geo_instance(n_uavs: int = 1) -> Instance:
    return geo.area_instance(
        geo.parse_area(AREA), LAUNCH, [900.0] * n_uavs, spacing=60.0, altitude=35.0
    )


@pytest.fixture
def peers() -> Iterator[Callable[..., ArduCopterPeer]]:
    made: list[ArduCopterPeer] = []

    def make(**kw: Any) -> ArduCopterPeer:
        peer = ArduCopterPeer(free_udp_port(), LAUNCH, **kw)
        peer.start()
        made.append(peer)
        return peer

    yield make
    for peer in made:
        peer.close()


def url(peer: ArduCopterPeer) -> str:
    return f"udpin://127.0.0.1:{peer.target[1]}"


def fleet_for(inst: Instance, peers: list[ArduCopterPeer], **options: Any) -> MavlinkFleet:
    fleet = make_fleet(
        "mavlink", inst, {"connections": [url(p) for p in peers], "timeout": 5, **options}
    )
    assert isinstance(fleet, MavlinkFleet)
    return fleet


def track_xy(inst: Instance, peer: ArduCopterPeer) -> np.ndarray:
    """The peer's flown track in the instance's metres."""
    with peer.lock:
        pts = list(peer.track)
    lonlat = [peer.latlon(n, e)[::-1] for n, e in pts]
    return np.asarray(geo.from_lonlat(inst, lonlat))


def distance_to_track(point: np.ndarray, track: np.ndarray) -> float:
    """Distance from ``point`` to the polyline ``track``."""
    a, b = track[:-1], track[1:]
    ab = b - a
    length2 = np.maximum((ab**2).sum(axis=1), 1e-12)
    t = np.clip(((point - a) * ab).sum(axis=1) / length2, 0.0, 1.0)
    closest = a + ab * t[:, None]
    return float(np.hypot(*(closest - point).T).min())


def step_until(engine: MissionEngine, done: Callable[[], bool], what: str) -> None:
    def poll() -> bool:
        engine.step(0.1)
        return done()

    wait_for(poll, GUARD, what, show=lambda: str(engine.state_message()["uavs"]))


def events(
    engine: MissionEngine, saved: list[dict[str, Any]], plans: list[dict[str, Any]] | None = None
) -> list[dict[str, Any]]:
    """Every event so far (the engine's outbox is taken as it goes; plans into ``plans``)."""
    out = engine.take_outbox()
    saved.extend(out.events)
    if plans is not None:
        plans.extend(out.plans)
    return saved


def changed_routes(plans: list[dict[str, Any]], visited: dict[int, Any], uav: str) -> int:
    """Plan versions giving ``uav`` a route other than what was left of its previous one."""
    changes, before = 0, None
    for p in plans:
        if uav not in p["routes"]:
            continue
        route = p["routes"][uav]
        if before is not None:
            left = [v for v in before if not (v in visited and visited[v][0] <= p["clock"])]
            changes += route != left
        before = route
    return changes


# -- 1. streams are asked for; unknown stays unknown ----------------------------------------------
def test_streams_are_asked_for_and_telemetry_is_the_vehicles(peers):
    inst = geo_instance()
    peer = peers()
    peer.battery = 0.55
    fleet = fleet_for(inst, [peer])
    try:
        tel = wait_for(
            lambda: [t for t in fleet.advance(0.1) if t.x is not None and t.battery is not None],
            GUARD,
            "a position and a battery",
        )[0]
        assert peer.streams  # it was asked (SET_MESSAGE_INTERVAL and REQUEST_DATA_STREAM)
        assert {33, 1, 42, 245, 74, 168} <= set(peer.streams)
        assert "REQUEST_DATA_STREAM" in peer.received
        # on the ground: no air data (they say nothing of the wind there), never a default
        assert (tel.velocity, tel.airspeed, tel.heading, tel.wind) == (None,) * 4
        assert tel.battery == pytest.approx(0.55)
        sx, sy = inst.coords[inst.source]
        assert math.hypot(tel.x - sx, tel.y - sy) < 1.0  # on the ground at the launch point
        # a reboot (or a new link): the vehicle forgets the rates; they are asked for again
        asked = set(STREAMS.values())  # air data too: VFR_HUD, WIND, WIND_COV
        assert {33, 1, 24, 42, 147, 245, 242, 74, 168, 231} == asked

        def settled() -> bool:  # fresh, and every request sent so far answered
            n = sum(c == 511 for c, _ in peer.commands)
            return fleet.links[0].quiet_since is None and n % len(asked) == 0 and n > 0

        wait_for(settled, GUARD, "the rates set and answered")
        with peer.lock:
            before = sum(c == 511 for c, _ in peer.commands)
            peer.streams.clear()
            # silent until the test has seen the telemetry go stale: the fleet asks again at
            # once, and a loaded test thread could miss a stale spell of a few milliseconds
            peer.silent = True
        wait_for(lambda: [t for t in fleet.advance(0.1) if t.x is None], GUARD, "stale telemetry")
        with peer.lock:
            peer.silent = False  # it streams what it was asked for since it forgot the rates
        wait_for(lambda: [t for t in fleet.advance(0.1) if t.x is not None], GUARD, "fresh again")
        # MAVSDK sends commands one at a time: the first answers make it fresh again
        wait_for(
            lambda: sum(c == 511 for c, _ in peer.commands) >= before + len(asked),
            GUARD,
            "every rate asked for again",
        )
        assert {33, 1, 42, 245, 74, 168} <= set(peer.streams)
    finally:
        fleet.close()


def test_a_vehicle_that_streams_nothing_is_stale_and_raises_an_alert(peers):
    inst = geo_instance()
    peer = peers()
    peer.message = lambda msgid: None  # type: ignore[method-assign]  # heartbeats only
    fleet = fleet_for(inst, [peer], timeout=2, ready_timeout=1)
    try:
        notices: list[Any] = []

        def alerted() -> bool:
            for t in fleet.advance(0.1):
                assert (t.x, t.y, t.battery) == (None, None, None)  # never a default
                notices.extend(t.notices)
            return any(n.kind == "no_telemetry" for n in notices)

        wait_for(alerted, GUARD, "a no_telemetry alert")
        text = next(n.message for n in notices if n.kind == "no_telemetry")
        assert text.startswith("UAV 1: heartbeats but no position and battery")
        engine = MissionEngine("m", inst, fleet, planner="gb")
        engine.initial_plan()
        engine.start()
        engine.step(0.1)
        assert engine.tracks[0].stale and engine.state_message()["uavs"][0]["stale"]
        assert engine.tracks[0].battery == 1.0  # the engine's prior, never overwritten
        # the start waits for the pre-flight checks, then gives up without sending anything
        step_until(engine, lambda: engine.state != "running", "the start to give up")
        refused = [e for e in engine.outbox.events if e["kind"] == "refused"]
        assert "not ready to fly" in refused[0]["message"]
        assert "no position, no battery reading" in refused[0]["message"]
        assert peer.uploads == 0 and not peer.armed
    finally:
        fleet.close()


# -- 2. a full flight: evidence-only visits, planned RTL, retried boot upload, speed -----------
def test_a_mission_flown_on_the_peer(peers):
    inst = geo_instance()
    peer = peers(timescale=25.0, battery_per_s=1e-4, refuse_uploads=2)
    fleet = fleet_for(inst, [peer])
    seen: list[dict[str, Any]] = []
    try:
        engine = MissionEngine("m", inst, fleet, planner="gb", replan_every=1.0)
        engine.initial_plan()
        route = list(engine.tracks[0].route)
        engine.start()
        plans: list[dict[str, Any]] = []
        events(engine, seen, plans)
        step_until(engine, lambda: engine.state == "completed", "the mission to complete")
        kinds = [e["kind"] for e in events(engine, seen, plans)]
        assert "return_early" not in kinds and "refused" not in kinds, seen
        # refused as right after boot (TOO_MANY_MISSION_ITEMS), retried until accepted
        assert peer.refused_uploads == 2
        # periodic replans (every second) of an unchanged route upload nothing
        assert len(plans) > 3
        assert peer.uploads == 1 + changed_routes(plans, engine.visited, "0")
        # the first mission takes off; a replan in flight may upload others (counted above)
        home, takeoff, speed, *waypoints, rtl = peer.missions[0]
        assert (home.seq, takeoff.command, speed.command, rtl.command) == (0, 22, 178, 20)
        assert speed.param2 == pytest.approx(inst.speed)
        assert len(waypoints) == len([v for v in route if v != inst.source])
        # every visit lies on the flown track; every waypoint was visited
        track = track_xy(inst, peer)
        assert set(engine.visited) == {v for v in route if v != inst.source}
        for node in engine.visited:
            assert distance_to_track(inst.coords[node], track) <= 5.0
        assert not peer.armed and peer.landed
        # in calm air its WIND says exactly 0 (ArduPilot not estimating): no estimate;
        # a copter's VFR_HUD (ground speed, yaw) is no air data: the wind, if any, from
        # tracks
        assert not {"air", "autopilot"} & {o.kind for o in engine.winds.observations}
        assert engine.instance.calm
    finally:
        fleet.close()


# -- 2b. the wind, from the vehicle's air data or its own estimate ----------------------------
@pytest.mark.parametrize(
    ("plane", "send_wind"), [(False, True), (True, False)], ids=["copter-WIND", "plane-VFR_HUD"]
)
def test_the_wind_flown_in_is_estimated_and_replanned_with(peers, monkeypatch, plane, send_wind):
    from swarmsearch.c2 import mission

    monkeypatch.setattr(mission, "WIND_CHECK_EVERY", 1.0)  # mission (wall) seconds
    inst = geo_instance()
    wind = (3.0, -2.0)  # east, north: 3.6 m/s from about 304 deg, airspeed 10 m/s
    peer = peers(
        timescale=25.0,
        battery_per_s=1e-4,
        boot_busy=0.0,
        wind=wind,
        send_wind=send_wind,
        plane=plane,
    )
    fleet = fleet_for(inst, [peer], rate=10)
    seen: list[dict[str, Any]] = []
    try:
        engine = MissionEngine("m", inst, fleet, planner="gb")
        engine.initial_plan()
        engine.start()
        step_until(engine, lambda: engine.instance.wind != (0.0, 0.0), "a wind estimate")
        estimate = engine.instance.wind
        plans: list[dict[str, Any]] = []
        kinds = [e["kind"] for e in events(engine, seen, plans)]
        assert "wind" in kinds, seen
        assert any("wind changed" in p["reason"] for p in plans), [p["reason"] for p in plans]
        error = math.hypot(estimate[0] - wind[0], estimate[1] - wind[1])
        # the estimate is the best source's: the autopilot's WIND, else air data (a leg
        # flown while that report was stale, as on a loaded machine, adds a track
        # observation, which the error bound below would not meet)
        kinds_seen = {o.kind for o in engine.winds.observations}
        best = "autopilot" if send_wind else "air"
        assert best in kinds_seen and (send_wind or "autopilot" not in kinds_seen), kinds_seen
        # WIND is the wind itself (float32); air data are exact in the peer up to VFR_HUD's
        # whole-degree heading (0.5 deg at 10 m/s airspeed: 0.09 m/s) and samples of
        # velocity and heading taken either side of a turn (the median drops them)
        assert error <= (0.01 if send_wind else 0.25), (estimate, error)
        print(f"wind estimate {estimate}, error {error:.3f} m/s")
        step_until(engine, lambda: engine.state == "completed", "the mission to complete")
        kinds = [e["kind"] for e in events(engine, seen)]
        assert "refused" not in kinds and "return_early" not in kinds, seen
    finally:
        fleet.close()


def test_progress_reported_before_the_set_current_returns_counts_for_the_new_mission(
    peers, monkeypatch
):
    """In flight ArduPilot moves on from the item set current at once (past the speed item
    to the first waypoint), and progress is reported on change only: when those reports
    come in before the link's own thread is back from the set-current (a loaded machine
    deschedules it), the new mission's progress must still count as its own. It did not:
    no visit of that mission was credited by progress (a restart test met it under load).
    """
    import time

    from swarmsearch.vehicles.mavsdk_link import MavsdkVehicle

    inst = geo_instance()
    peer = peers(timescale=6.0, battery_per_s=1e-4, boot_busy=0.0)
    fleet = fleet_for(inst, [peer])
    link = fleet.links[0]
    slow = {"on": False}
    set_current = MavsdkVehicle.set_current_item

    def descheduled(self: Any, seq: int) -> None:
        set_current(self, seq)
        if slow["on"]:  # the thread comes back late, after the vehicle's reports
            wait_for(lambda: peer.current > seq, GUARD, "the vehicle past the speed item")
            with peer.lock:  # and the periodic reports are lost for a while: only changes
                peer.silent = True
            time.sleep(0.2)  # MAVSDK has handed the reports on

    monkeypatch.setattr(MavsdkVehicle, "set_current_item", descheduled)

    def flown() -> Any:
        with link.lock:
            f = link.flown
            return None if f is None else (f.set_ok, f.confirmed, set(f.reached), list(f.nodes))

    try:
        fleet.upload(0, [1, 2, 3, inst.source])
        wait_for(lambda: (f := flown()) is not None and len(f[2]) >= 1, GUARD, "a first node")
        slow["on"] = True
        fleet.upload(0, [5, 6, 7, inst.source])
        wait_for(lambda: (f := flown()) is not None and f[0] and f[3] == [5, 6, 7], GUARD, "set")
        wait_for(lambda: flown()[1], 5.0, "the new mission's progress confirmed")
        with peer.lock:
            peer.silent = False
        peer.fast_forward(25.0)
        wait_for(lambda: flown()[2] == {0, 1, 2}, GUARD, "every node of the new mission")
    finally:
        fleet.close()


def test_a_uav_sent_to_a_sighting_holds_over_it(peers):
    """A route that ends away from home (the engine's loiter) ends in LOITER_UNLIM over
    its last node: the vehicle stays there, as the simulator does, until sent home (the
    mission's usual RTL item would have flown it home from the survivor)."""
    inst = geo_instance()
    peer = peers(timescale=25.0, battery_per_s=1e-4)
    fleet = fleet_for(inst, [peer])
    try:
        engine = MissionEngine("m", inst, fleet, planner="gb")
        engine.initial_plan()
        engine.start()
        step_until(engine, lambda: len(engine.visited) >= 2, "two visits")
        route = [v for v in engine.tracks[0].route if v != inst.source]
        node = engine.loiter(0, *inst.coords[route[-1]])
        assert node == route[-1]

        def over_it() -> bool:
            here = track_xy(inst, peer)[-1]
            return engine.tracks[0].status == "holding" and math.dist(here, inst.coords[node]) < 3

        step_until(engine, over_it, "holding over the sighting")
        loiter = peer.items[-1]
        assert loiter.command == 17 and 20 not in [it.command for it in peer.items]
        with peer.lock:
            since = peer.sim_time
        step_until(engine, lambda: peer.sim_time > since + 60.0, "a minute over it")
        assert over_it() and not peer.landed and peer.mode == AUTO
        engine.rtl(0)
        step_until(engine, lambda: engine.state == "completed", "home again")
        assert peer.landed and engine.tracks[0].status == "home"
    finally:
        fleet.close()


# -- 3. pre-flight readiness and refusals ---------------------------------------------------------
def test_not_ready_is_reported_and_nothing_is_armed(peers):
    inst = geo_instance()
    peer = peers(gps_after=1e9)
    fleet = fleet_for(inst, [peer], ready_timeout=1)
    seen: list[dict[str, Any]] = []
    try:
        engine = MissionEngine("m", inst, fleet, planner="gb")
        engine.initial_plan()
        engine.start()
        step_until(engine, lambda: engine.state != "running", "the start to fail")
        assert engine.state == "paused" and engine.active  # startable again, fleet open
        refused = [e for e in events(engine, seen) if e["kind"] == "refused"]
        assert refused and "no 3D GPS fix" in refused[0]["message"]
        assert "PreArm: Need 3D Fix" in " ".join(e["message"] for e in seen)
        assert not peer.armed and peer.uploads == 0
    finally:
        fleet.close()


def test_a_refused_mode_change_disarms_and_keeps_the_mission_startable(peers):
    inst = geo_instance()
    peer = peers(refuse_auto=1, timescale=25.0, battery_per_s=1e-4, boot_busy=0.0)
    fleet = fleet_for(inst, [peer])
    seen: list[dict[str, Any]] = []
    try:
        engine = MissionEngine("m", inst, fleet, planner="gb")
        engine.initial_plan()
        engine.start()
        step_until(engine, lambda: engine.state != "running", "the start to be refused")
        assert engine.state == "paused"
        refused = [e for e in events(engine, seen) if e["kind"] == "refused"]
        assert "Mode change to AUTO failed: requires position" in refused[0]["message"]
        assert refused[0]["message"].startswith("UAV 1: mission start failed")
        wait_for(lambda: not peer.armed, GUARD, "the vehicle disarmed again")
        engine.resume()  # the operator tries again: now it flies
        step_until(engine, lambda: peer.mode == AUTO and not peer.landed, "a take-off")
        assert engine.state == "running"
    finally:
        fleet.close()


# -- 4. a server restart in flight ----------------------------------------------------------------
def test_a_restart_in_flight_keeps_flying_and_records_no_false_visit(peers):
    inst = geo_instance()
    peer = peers(timescale=6.0, battery_per_s=1e-4, boot_busy=0.0)
    fleet = fleet_for(inst, [peer])
    seen: list[dict[str, Any]] = []
    try:
        engine = MissionEngine("m", inst, fleet, planner="gb")
        engine.initial_plan()
        route = [v for v in engine.tracks[0].route if v != inst.source]
        engine.start()
        step_until(engine, lambda: len(engine.visited) >= 3, "three visits")
        saved, visited = engine.checkpoint(), dict(engine.visited)
    finally:
        fleet.close()  # the server dies; the vehicle flies on
    reached_before = len(peer.reached)
    wait_for(lambda: len(peer.reached) >= reached_before + 2, GUARD, "the peer flying on")
    uploads = peer.uploads
    again = restore_fleet("mavlink", inst, saved["fleet"])
    try:
        # lost_after shorter than the outage: the server's absence is no vehicle's silence
        engine = MissionEngine("m", inst, again, planner="gb", lost_after=1.0)
        engine.restore(saved, visited)
        engine.replan("server restarted")  # what the service does: it waits for telemetry
        assert peer.uploads == uploads
        step_until(engine, lambda: peer.uploads > uploads, "the new mission")
        assert "server restarted" in engine.outbox.plans[-1]["reason"] or any(
            "server restarted" in p["reason"] for p in engine.outbox.plans
        )
        assert [it.command for it in peer.items[:2]] == [16, 178]  # home, speed: no takeoff
        wait_for(lambda: peer.set_current[-1][1] == peer.uploads, GUARD, "set current")
        assert peer.set_current[-1][0] == 1  # the new first item, after the new upload
        link = again.links[0]

        def confirmed() -> bool:  # the link counts the new mission's progress as its own
            with link.lock:
                return link.flown is not None and link.flown.confirmed

        # only then faster: a peer sped up before the link heard the new mission's index
        # passes its first waypoint unheard, and no progress after it counts (the index
        # could still be the old mission's)
        step_until(engine, confirmed, "the new mission confirmed")
        peer.fast_forward(25.0)  # the restart is over: the rest of the flight, faster
        step_until(engine, lambda: engine.state == "completed", "the mission to complete")
        kinds = [e["kind"] for e in events(engine, seen)]
        assert "refused" not in kinds and "lost" not in kinds, seen
        track = track_xy(inst, peer)
        for node in engine.visited:
            assert distance_to_track(inst.coords[node], track) <= 5.0, node
        assert set(route) <= set(engine.visited)  # what was flown in the outage is flown again
        # it never landed in between: one take-off, one landing
        assert peer.texts.count("Disarming motors") == 1
    finally:
        again.close()


# -- 5. the real firmware (optional) ------------------------------------------------------------
@pytest.mark.skipif(
    not os.environ.get("SWARMSEARCH_TEST_ARDUPILOT"),
    reason="set SWARMSEARCH_TEST_ARDUPILOT=/path/to/arducopter (ArduPilot SITL) to fly it",
)
def test_real_arducopter_sitl(tmp_path: Path):
    binary = os.environ["SWARMSEARCH_TEST_ARDUPILOT"]
    defaults = os.environ.get("SWARMSEARCH_TEST_ARDUPILOT_DEFAULTS")
    port = free_port()
    lat, lon = LAUNCH
    # --base-port must come before -I (ArduPilot's SITL command line)
    cmd = [binary, "--model", "quad", "--home", f"{lat},{lon},500,0", "--base-port", str(port)]
    cmd += ["-I0"]
    if defaults:
        cmd += ["--defaults", defaults]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    inst = geo_instance()
    seen: list[dict[str, Any]] = []
    try:
        fleet = make_fleet(
            "mavlink",
            inst,
            {"connections": [f"tcpout://127.0.0.1:{port}"], "timeout": 30, "ready_timeout": 120},
        )
        try:
            engine = MissionEngine("m", inst, fleet, planner="gb")
            engine.initial_plan()
            engine.start()

            def done() -> bool:
                engine.step(0.5)
                return engine.state != "running"

            wait_for(done, 900, "the SITL mission to end", interval=0.5)
            kinds = [e["kind"] for e in events(engine, seen)]
            assert engine.state == "completed", seen
            assert "return_early" not in kinds and "no_telemetry" not in kinds, seen
            assert engine.visited
        finally:
            fleet.close()
    finally:
        proc.terminate()
        proc.wait(10)


# -- 5. the whole server: two vehicles, one RTL, SIGKILL mid-flight, restart ------------------
@pytest.mark.slow
def test_server_sigkill_mid_flight_with_two_vehicles(peers, tmp_path):
    import signal

    httpx = pytest.importorskip("httpx")
    pytest.importorskip("uvicorn")
    from c2support import serve

    aps = [peers(timescale=4.0, battery_per_s=1e-4, boot_busy=0.0) for _ in range(2)]
    db, port = tmp_path / "c2.db", free_port()
    base = f"http://127.0.0.1:{port}"

    def get(path: str) -> Any:
        r = httpx.get(f"{base}{path}", timeout=10)
        r.raise_for_status()
        return r.json()

    body = {
        "geojson": AREA,
        "launch": list(LAUNCH),
        "budgets": [900, 900],
        "spacing": 50,
        "altitude": 35,
        "planner": "gb",
        "fleet": "mavlink",
        "mavlink": {"connections": [url(p) for p in aps], "timeout": 5},
        "start": True,
    }
    with serve(db, port, "--sim", "0") as proc:
        r = httpx.post(f"{base}/api/missions", json=body, headers=CSRF, timeout=60)
        assert r.status_code == 201, r.text
        mid = r.json()["mission"]
        wait_for(lambda: len(get(f"/api/missions/{mid}/visits")) >= 3, GUARD, "visits")
        busy = max(range(2), key=lambda k: len(aps[k].reached))
        rtl = f"{base}/api/missions/{mid}/uavs/{busy + 1}/rtl"  # the API counts UAVs from 1
        assert httpx.post(rtl, headers=CSRF, timeout=10).is_success
        wait_for(lambda: aps[busy].mode == 6, GUARD, "the RTL flown")  # ArduCopter RTL
        clock = get(f"/api/missions/{mid}")["clock"]
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    other = 1 - busy
    reached = len(aps[other].reached)
    wait_for(lambda: len(aps[other].reached) > reached, GUARD, "flying on while down")
    with serve(db, port, "--sim", "0"):
        # the restarted server replans once it hears the vehicles again (and uploads what
        # changed), unless both landed while it was down (a slow restart on a loaded
        # machine); after that the rest of the flight needs no real-time pace
        wait_for(
            lambda: (
                get(f"/api/missions/{mid}")["state"] == "completed"
                or any("server restarted" in p["reason"] for p in get(f"/api/missions/{mid}/plans"))
            ),
            GUARD,
            "the replan after the restart",
            show=lambda: str([p["reason"] for p in get(f"/api/missions/{mid}/plans")]),
        )
        for ap in aps:
            ap.fast_forward(20.0)
        wait_for(
            lambda: get(f"/api/missions/{mid}")["state"] == "completed",
            60,
            "the mission to complete after the restart",
            show=lambda: str(get(f"/api/missions/{mid}")["uavs"]),
        )
        state = get(f"/api/missions/{mid}")
        visits = get(f"/api/missions/{mid}/visits")
        evs = get(f"/api/missions/{mid}/events")
        inst = Instance.from_dict(get(f"/api/missions/{mid}/instance"))
    kinds = [e["kind"] for e in evs]
    assert "refused" not in kinds and "lost" not in kinds and "no_telemetry" not in kinds, evs
    assert state["clock"] > clock
    for v in visits:  # every visit on the track of the UAV it is credited to
        track = track_xy(inst, aps[v["uav"] - 1])  # UAVs from 1 in the API
        assert distance_to_track(inst.coords[v["node"]], track) <= 5.0, v
    for ap in aps:  # one take-off and one landing each, both home
        assert ap.texts.count("Disarming motors") == 1 and ap.landed
        assert math.hypot(ap.north, ap.east) < 2.0


# -- 6. the flight test (paper Fig. 9) on two vehicles ----------------------------------------
def test_experiment_flights_on_two_vehicles(peers, tmp_path, capsys):
    import csv

    from swarmsearch.cli import main

    inst = geo_instance(2)
    inst.save(tmp_path / "inst.json")
    aps = [peers(timescale=10.0, battery_per_s=1e-3, boot_busy=0.0) for _ in range(2)]
    out = tmp_path / "out"
    argv = ["experiment", "flights", "--instance", str(tmp_path / "inst.json")]
    argv += ["--fleet", "mavlink", "--connect", url(aps[0]), "--connect", url(aps[1])]
    code = main([*argv, "--repetitions", "1", "--dt", "0.2", "-o", str(out)])
    text, err = capsys.readouterr()
    assert code == 0, err
    assert "flight 1/2 (gb 1/1): flying" in err and "flight 2/2 (dp 1/1)" in err
    names = sorted(p.name for p in out.iterdir())
    assert names == ["fig9a-waypoints.png", "fig9b-battery.png", "report.md", "series.csv"]
    report = (out / "report.md").read_text()
    assert "| gb | 1 |" in report and "| dp | 1 |" in report and "MAVLink vehicles" in report
    with open(out / "series.csv") as fh:
        rows = [r for r in csv.DictReader(fh) if r["kind"] == "flown"]
    last = {(r["planner"], int(r["uav"])): r for r in rows}  # the last sample of each curve
    # every waypoint flown is one the vehicles reached (their MISSION_ITEM_REACHED)
    flown = sum(int(r["visited"]) for r in last.values())
    assert flown == sum(len(ap.waypoints_reached) for ap in aps) > 0
    for name in ("gb", "dp"):
        plan = swarmsearch.plan(inst, name, reserve=0.15)
        assert sum(int(last[name, k]["visited"]) for k in (1, 2)) == len(plan.visited) - 1
    # the battery used is the vehicles' own: their drop over both flights (1 % steps)
    for k, ap in enumerate(aps, start=1):
        used = sum(float(last[name, k]["battery_used"]) for name in ("gb", "dp"))
        assert used == pytest.approx(1.0 - ap.battery, abs=0.03)
        assert ap.landed and not ap.armed and ap.texts.count("Disarming motors") == 2
    assert "ran out: 0" in text
