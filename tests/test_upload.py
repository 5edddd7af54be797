"""``swarmsearch upload`` for real, on loopback, against two independent autopilot sides.

1. MAVSDK's ``MissionRawServer`` (MAVSDK in autopilot mode, PX4-style: item 0 is the
   takeoff).
2. A hand-written autopilot on pymavlink's MAVLink 2 codec that announces itself as
   ArduPilot and runs the mission protocol itself (``MISSION_COUNT`` ->
   ``MISSION_REQUEST_INT`` -> ``MISSION_ITEM_INT`` -> ``MISSION_ACK``), so the
   uploader must put the home position first.

Every received item is compared with the plan through an independent projection.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from c2support import free_udp_port
from needs import unavailable
from swarmsearch import Plan, geo
from swarmsearch.cli import main
from swarmsearch.vehicles.mission import mission_nodes
from test_geo import geo_plan

try:
    import mavsdk
    from mavsdk.plugins.mission_raw_server.mission_raw_server import MissionRawServer
    from pymavlink.dialects.v20 import common as mavlink2
except Exception as err:  # not installed, or the native library cannot load here
    unavailable(f"MAVSDK cannot run here: {err}", module=True)

mavsdk.log_subscribe(lambda *_: True)


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory: pytest.TempPathFactory) -> tuple[Plan, str]:
    plan = geo_plan()
    path = tmp_path_factory.mktemp("upload") / "plan.json"
    plan.save(path)
    return plan, str(path)


def check_items(plan: Plan, k: int, items: list[Any], home: bool) -> None:
    """The received items are UAV k's mission: [home,] takeoff, speed, waypoints, RTL."""
    frame = geo.frame_of(plan.instance)
    nodes = mission_nodes(plan, k)
    assert [it.seq for it in items] == list(range(len(items)))
    if home:
        first, *items = items
        assert (first.command, first.frame) == (16, 0)
        assert (first.x, first.y) == (round(frame.lat * 1e7), round(frame.lon * 1e7))
    takeoff, speed, *waypoints, rtl = items
    assert (takeoff.command, takeoff.frame, takeoff.z) == (22, 3, frame.altitude)
    # DO_CHANGE_SPEED before the first waypoint: airspeed (0), the UAV's planned speed
    assert (speed.command, speed.param1, speed.param2) == (178, 0, plan.instance.speeds[k])
    assert rtl.command == 20 and len(waypoints) == len(nodes)
    assert {(w.command, w.frame, w.z, w.mission_type) for w in waypoints} == {
        (16, 3, frame.altitude, 0)
    }
    lonlat = np.array([[w.y / 1e7, w.x / 1e7] for w in waypoints])
    error = np.hypot(*(geo.from_lonlat(plan.instance, lonlat) - plan.instance.coords[nodes]).T)
    assert error.max() < 0.1  # 1e-7 degrees is about 1 cm


# -- 1. MAVSDK MissionRawServer ------------------------------------------------------------------
@pytest.fixture
def mavsdk_autopilot() -> Iterator[tuple[int, list[Any], threading.Event]]:
    port = free_udp_port()
    sdk = mavsdk.Mavsdk(
        mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.AUTOPILOT)
    )
    sdk.add_any_connection(f"udpout://127.0.0.1:{port}")
    server = MissionRawServer(sdk.server_component())
    received: list[Any] = []
    done = threading.Event()

    def incoming(result: Any, mission: Any, _user_data: Any) -> None:
        received.extend(mission.mission_items)
        done.set()

    server.subscribe_incoming_mission(incoming)
    yield port, received, done
    sdk.destroy()


@pytest.mark.parametrize("uav", [1, 2])
def test_upload_to_mavsdk_autopilot(plan_file, mavsdk_autopilot, capsys, uav):
    plan, path = plan_file
    port, received, done = mavsdk_autopilot
    argv = ["upload", path, "--uav", str(uav), "--connection", f"udpin://127.0.0.1:{port}"]
    code = main([*argv, "--timeout", "10"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert done.wait(20.0)
    assert f"({len(received)} items)" in out
    check_items(plan, uav - 1, received, home=False)


# -- 2. an ArduPilot-like autopilot on pymavlink ---------------------------------------------------
class PymavlinkAutopilot(threading.Thread):
    """Autopilot side of the MAVLink mission protocol, written against pymavlink only."""

    def __init__(self, port: int) -> None:
        super().__init__(daemon=True)
        self.target = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.1)
        self.mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        self.items: dict[int, Any] = {}
        self.count: int | None = None
        self.accepted = threading.Event()
        self.stop = threading.Event()
        self.peer: tuple[int, int] = (0, 0)

    def send(self, msg: Any) -> None:
        self.sock.sendto(msg.pack(self.mav), self.target)

    def heartbeat(self) -> None:
        self.send(
            self.mav.heartbeat_encode(
                mavlink2.MAV_TYPE_QUADROTOR,
                mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                0,
                mavlink2.MAV_STATE_STANDBY,
            )
        )

    def request_next(self) -> None:
        assert self.count is not None
        missing = [s for s in range(self.count) if s not in self.items]
        if missing:
            self.send(self.mav.mission_request_int_encode(*self.peer, missing[0], 0))
        else:
            self.send(self.mav.mission_ack_encode(*self.peer, mavlink2.MAV_MISSION_ACCEPTED, 0))
            self.accepted.set()

    def handle(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "MISSION_COUNT" and msg.mission_type == 0:
            self.peer = (msg.get_srcSystem(), msg.get_srcComponent())
            self.count, self.items = msg.count, {}
            self.request_next()
        elif kind == "MISSION_ITEM_INT" and self.count is not None:
            self.items[msg.seq] = msg
            self.request_next()

    def run(self) -> None:
        last = 0.0
        while not self.stop.is_set():
            if time.monotonic() - last > 0.25:
                self.heartbeat()
                last = time.monotonic()
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            for msg in self.mav.parse_buffer(data) or []:
                self.handle(msg)


@pytest.fixture
def ardupilot() -> Iterator[PymavlinkAutopilot]:
    peer = PymavlinkAutopilot(free_udp_port())
    peer.start()
    yield peer
    peer.stop.set()
    peer.join(2.0)
    peer.sock.close()


def test_upload_to_ardupilot_puts_home_first(plan_file, ardupilot, capsys):
    plan, path = plan_file
    url = f"udpin://127.0.0.1:{ardupilot.target[1]}"
    code = main(["upload", path, "--uav", "2", "--connection", url, "--timeout", "10"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert ardupilot.accepted.is_set()
    items = [ardupilot.items[s] for s in sorted(ardupilot.items)]
    assert len(items) == ardupilot.count == len(mission_nodes(plan, 1)) + 4
    check_items(plan, 1, items, home=True)


# -- errors ---------------------------------------------------------------------------------
def test_no_vehicle_times_out(plan_file, capsys):
    _, path = plan_file
    url = f"udpin://127.0.0.1:{free_udp_port()}"
    code = main(["upload", path, "--uav", "1", "--connection", url, "--timeout", "1"])
    err = capsys.readouterr().err
    # the timeout it gave up after is the one asked for (no wall-clock check: speed is
    # for the benchmarks)
    assert code == 2 and "no vehicle answered" in err and "within 1 s" in err
    assert err.count("\n") == 1


@pytest.mark.parametrize(
    ("uav", "message"), [(3, "UAV 3 stays home"), (7, "the plan has UAVs 1..3")]
)
def test_upload_refuses_missing_missions(plan_file, capsys, uav, message):
    _, path = plan_file
    code = main(["upload", path, "--uav", str(uav), "--connection", "udpin://127.0.0.1:9"])
    err = capsys.readouterr().err
    assert code == 2 and message in err


def test_bad_connection_url(plan_file, capsys):
    _, path = plan_file
    code = main(
        ["upload", path, "--uav", "1", "--connection", "carrier-pigeon://x", "--timeout", "1"]
    )
    err = capsys.readouterr().err
    assert code == 2 and "cannot open connection" in err


# -- 3. an autopilot that just booted (ArduPilot refuses uploads in its first second) -------------
def test_upload_right_after_boot_is_retried(plan_file, capsys):
    from ardupilot_peer import ArduCopterPeer

    plan, path = plan_file
    peer = ArduCopterPeer(free_udp_port(), refuse_uploads=2)
    peer.start()
    try:
        url = f"udpin://127.0.0.1:{peer.target[1]}"
        code = main(["upload", path, "--uav", "1", "--connection", url, "--timeout", "10"])
        err = capsys.readouterr().err
        assert code == 0, err
        assert (peer.refused_uploads, peer.uploads) == (2, 1)
        check_items(plan, 0, peer.uploaded_raw, home=True)
    finally:
        peer.close()


def test_upload_refused_for_good_says_why(plan_file, capsys):
    from ardupilot_peer import ArduCopterPeer

    _, path = plan_file
    peer = ArduCopterPeer(free_udp_port(), refuse_uploads=10**6)
    peer.start()
    try:
        url = f"udpin://127.0.0.1:{peer.target[1]}"
        code = main(["upload", path, "--uav", "1", "--connection", url, "--timeout", "1"])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1
        assert "TOO_MANY_MISSION_ITEMS" in err and "first seconds after boot" in err
        assert peer.refused_uploads >= 3  # retried, then given up
    finally:
        peer.close()
