"""What a MAVLink link reports before it knows a vehicle's flight state.

A link that has just connected (a C2 server restarted while the vehicle flies) may hear
positions and battery before the heartbeat's flight mode and the landed state. It must
not call that vehicle ``idle``: the engine took it for one on the ground and ended a
mission that was flying (seen under load in the restart tests). The autopilot here is a
scripted stand-in for the vehicle side of :class:`~swarmsearch.vehicles.protocol.Autopilot`:
it delivers exactly the telemetry a test gives it and accepts every command.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import pytest

from c2support import MAVLINK_AREA as AREA
from c2support import MAVLINK_LAUNCH as LAUNCH
from c2support import wait_for
from swarmsearch import geo
from swarmsearch.c2.mavlink_fleet import MavlinkFleet
from swarmsearch.c2.mission import MissionEngine
from swarmsearch.instance import Instance


class ScriptedAutopilot:
    """Telemetry only when the test says; every command accepted."""

    def __init__(self) -> None:
        self.callback: Callable[[str, Any], None] | None = None
        self.uploads = 0

    @property
    def system_id(self) -> int:
        return 1

    @property
    def is_ardupilot(self) -> bool:
        return True

    def watch(self, callback: Callable[[str, Any], None]) -> None:
        self.callback = callback

    def say(self, kind: str, value: Any) -> None:
        assert self.callback is not None
        self.callback(kind, value)

    def request_telemetry(self, rate_hz: float) -> None:
        pass

    def upload_mission(self, items: Sequence[Any]) -> None:
        self.uploads += 1

    def arm(self) -> None: ...
    def disarm(self) -> None: ...
    def set_current_item(self, seq: int) -> None: ...
    def start_mission(self) -> None: ...
    def hold(self) -> None: ...
    def return_to_launch(self) -> None: ...
    def cancel_upload(self) -> None: ...
    def close(self) -> None: ...


def geo_instance() -> Instance:
    return geo.area_instance(geo.parse_area(AREA), LAUNCH, [900.0], spacing=60.0, altitude=35.0)


@pytest.fixture
def link() -> Any:
    inst = geo_instance()
    ap = ScriptedAutopilot()
    fleet = MavlinkFleet(inst, {"connections": ["udpin://127.0.0.1:1"]}, connect=lambda *_: ap)
    yield inst, fleet, ap
    fleet.close()


def position_of(inst: Instance, node: int) -> tuple[float, float, float]:
    lon, lat = geo.to_lonlat(inst, [node])[0]
    return float(lat), float(lon), 35.0


def test_position_without_mode_or_landed_state_is_no_mode(link):
    inst, fleet, ap = link
    ap.say("position", position_of(inst, 3))
    ap.say("battery", 0.8)
    (tel,) = fleet.advance(0.1)
    assert tel.mode is None and tel.x is not None and tel.battery == pytest.approx(0.8)
    ap.say("flight_mode", "MISSION")
    ap.say("landed_state", "IN_AIR")
    (tel,) = fleet.advance(0.1)
    assert tel.mode == "mission"


def test_armed_on_the_ground_in_a_manual_mode_is_still_idle(link):
    inst, fleet, ap = link
    ap.say("position", position_of(inst, inst.source))
    ap.say("battery", 1.0)
    ap.say("flight_mode", "MANUAL")
    ap.say("landed_state", "ON_GROUND")
    (tel,) = fleet.advance(0.1)
    assert tel.mode == "idle"


def test_a_restored_mission_goes_on_while_the_new_link_knows_only_positions(link):
    """The engine restored mid-flight keeps the UAV flying until the link knows its state:
    with ``idle`` it ended the mission at once (coverage of the visits before the restart)."""
    inst, fleet, ap = link
    engine = MissionEngine("m", inst, fleet, planner="gb")
    engine.initial_plan()
    engine.tracks[0].status = "flying"  # as a restore of a flying UAV leaves it
    engine.state = "running"
    ap.say("position", position_of(inst, 3))
    ap.say("battery", 0.8)
    for _ in range(5):
        engine.step(0.1)
    assert engine.state == "running" and engine.tracks[0].status == "flying"
    ap.say("flight_mode", "MISSION")
    ap.say("landed_state", "IN_AIR")
    wait_for(lambda: (engine.step(0.1), engine.tracks[0].status == "flying")[1], 5.0, "flying")
    assert engine.state == "running"


def test_the_route_end_comes_with_every_visit_before_it(link, monkeypatch):
    """The last node reached and the RTL item made current on MAVSDK's thread between a
    report and the check of the route's end: the engine must not hear "returning" before
    that node's visit (it took the UAV for one returning early on its own, under load)."""
    inst, fleet, ap = link
    ap.say("armed", True)
    ap.say("landed_state", "IN_AIR")
    ap.say("flight_mode", "MISSION")
    ap.say("position", position_of(inst, 3))
    ap.say("battery", 0.9)
    nodes = [v for v in range(inst.n) if v != inst.source][:2]
    lnk = fleet.links[0]
    fleet.upload(0, [inst.source, *nodes, inst.source])
    wait_for(lambda: lnk.flown is not None and lnk.flown.set_ok, 5.0, "the upload")
    flown = lnk.flown
    assert flown is not None
    ap.say("current", (flown.seqs[0], flown.total))  # flying to the first node
    ap.say("current", (flown.seqs[1], flown.total))  # the first reached, on to the last
    wait_for(lambda: lnk.busy is None and lnk.pending is None, 5.0, "the mission started")
    (tel,) = fleet.advance(0.1)  # shows the mission flown: the command has taken effect
    assert tel.mode == "mission" and lnk.intent is None
    reported = list(tel.reached)
    report = lnk.report

    def racing(now: float) -> Any:
        got = report(now)
        ap.say("current", (flown.rtl, flown.total))  # the last reached, the RTL item current
        return got

    monkeypatch.setattr(lnk, "report", racing)
    modes = []
    for _ in range(3):
        (tel,) = fleet.advance(0.1)
        reported += tel.reached
        modes.append(tel.mode)
        if tel.mode == "rtl":
            assert reported == nodes, (modes, reported)
    assert modes[0] == "mission" and modes[-1] == "rtl", modes
