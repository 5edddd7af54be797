"""A small simulated ArduCopter on loopback UDP, written against pymavlink only.

It behaves like ArduPilot where the C2 server's MAVLink fleet has to cope with it:

* it sends only ``HEARTBEAT`` until asked: telemetry flows once the ground station sets
  message intervals (``MAV_CMD_SET_MESSAGE_INTERVAL``) or data stream rates
  (``REQUEST_DATA_STREAM``);
* before its GPS has a fix (``gps_after`` seconds of simulated time) it reports no fix,
  a failing pre-arm check in ``SYS_STATUS`` and a zero position, says so every 30 s
  (``PreArm: Need 3D Fix``, once someone listens), refuses to arm
  (``PreArm: Need 3D Fix``) and refuses AUTO (``Mode change to AUTO failed: requires
  position``), each time with a ``STATUSTEXT`` giving the reason and a refusing
  ``COMMAND_ACK``;
* mission item 0 is its home position (replaced by its own on upload); a new mission
  uploaded in flight keeps the current item index until ``MISSION_SET_CURRENT`` (or
  ``MAV_CMD_DO_SET_MISSION_CURRENT``);
* in the first ``boot_busy`` seconds after boot (and to the first ``refuse_uploads``
  uploads, so that tests need not race its clock) it answers ``MISSION_COUNT`` with
  ``MAV_MISSION_NO_SPACE`` (``TOO_MANY_MISSION_ITEMS`` to MAVSDK);
* armed in AUTO it flies its mission: takeoff climbs, ``DO_CHANGE_SPEED`` sets the
  speed, waypoints are flown straight at that speed (``WPNAV_SPEED``-like default
  ``speed``) and each is reported with ``MISSION_ITEM_REACHED`` within 2 m; the
  mission's RTL item and RTL mode fly home, land and disarm. LOITER/BRAKE hover.
* in a ``wind`` (``(east, north)`` m/s the air moves towards, as an instance's wind)
  the speed is its airspeed: legs are flown straight over the ground, crabbing into
  the wind, so the ground speed along a leg is what the wind triangle says and the
  nose points along the air velocity; it reports its ground velocity
  (``GLOBAL_POSITION_INT`` ``vx``, ``vy``, ``hdg``), airspeed and heading (``VFR_HUD``)
  and, with ``send_wind``, the wind it flies in (``WIND``, ardupilotmega; exactly 0 in
  calm air, as ArduPilot not estimating), all exact up to the messages' own resolution
  (cm/s, centidegrees, whole degrees in ``VFR_HUD``). As a copter (the default) its
  ``VFR_HUD`` is ArduCopter's without an airspeed sensor: the ground speed as airspeed,
  and its yaw (facing the next waypoint) as heading; with ``plane`` it heartbeats as a
  fixed wing with ArduPlane's mode numbers and its heading is the air velocity's.

Time runs at ``timescale`` simulated seconds per real second; tests wait on what the
peer reports (its state is readable from the test thread), never on its speed.
"""

from __future__ import annotations

import dataclasses
import math
import socket
import threading
import time
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

#: ArduCopter flight modes (``custom_mode`` of the heartbeat).
STABILIZE, AUTO, GUIDED, LOITER, RTL, LAND, BRAKE = 0, 3, 4, 5, 6, 9, 17
MODE_NAMES = {0: "STABILIZE", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL", 9: "LAND", 17: "BRAKE"}
#: ``REQUEST_DATA_STREAM`` groups and the messages ArduPilot sends for them.
#: ArduPlane's numbers of the modes it flies (``plane``): STABILIZE, AUTO, GUIDED, LOITER, RTL.
PLANE_MODES = {0: 2, 3: 10, 4: 15, 5: 12, 6: 11}
STREAM_GROUPS = {
    mav.MAV_DATA_STREAM_EXTENDED_STATUS: (1, 24, 42),  # SYS_STATUS, GPS_RAW_INT, MISSION_CURRENT
    mav.MAV_DATA_STREAM_POSITION: (33,),  # GLOBAL_POSITION_INT
    mav.MAV_DATA_STREAM_EXTRA2: (74,),  # VFR_HUD
    mav.MAV_DATA_STREAM_EXTRA3: (147, 245, 168),  # BATTERY_STATUS, EXTENDED_SYS_STATE, WIND
}
PREARM = mav.MAV_SYS_STATUS_PREARM_CHECK
R_EARTH = 6378137.0


@dataclasses.dataclass
class Item:
    seq: int
    command: int
    frame: int
    param1: float
    param2: float
    lat: float
    lon: float
    alt: float


class ArduCopterPeer(threading.Thread):
    """See the module docstring. ``port``: the UDP port the ground station listens on."""

    def __init__(
        self,
        port: int,
        home: tuple[float, float] = (47.3695, 8.5395),
        *,
        speed: float = 10.0,
        timescale: float = 4.0,
        boot_busy: float = 1.0,
        gps_after: float = 0.0,
        refuse_auto: int = 0,
        refuse_uploads: int = 0,
        battery_per_s: float = 0.002,
        sysid: int = 1,
        wind: tuple[float, float] = (0.0, 0.0),
        send_wind: bool = True,
        plane: bool = False,
    ) -> None:
        super().__init__(daemon=True, name=f"arducopter-peer-{port}")
        self.target = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.01)
        self.mav = mav.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.home = home
        self.default_speed = speed
        self.timescale = timescale
        self.boot_busy = boot_busy
        self.gps_after = gps_after
        self.refuse_auto = refuse_auto
        self.refuse_uploads = refuse_uploads
        self.battery_per_s = battery_per_s
        self.wind = (float(wind[0]), float(wind[1]))  # east, north
        self.send_wind = send_wind
        self.plane = plane
        self.yaw = 0.0  # degrees true the nose points (a copter faces its next waypoint)
        self.lock = threading.RLock()
        self.stop_event = threading.Event()
        # vehicle state (local metres north/east of home, altitude above home)
        self.sim_time = 0.0
        self.north = self.east = self.alt = 0.0
        self.armed = False
        self.mode = STABILIZE
        self.landed = True
        self.battery = 1.0
        self.speed = speed
        self.velocity = (0.0, 0.0)  # ground velocity north, east over the last step
        self.items: list[Item] = [self._home_item()]
        self.current = 0
        self.streams: dict[int, float] = {}  # message id -> interval in s (real time)
        self.silent = False  # streams nothing while set (rates asked for are still kept)
        self.last_sent: dict[int, float] = {}
        # what happened, for the tests
        self.received: list[str] = []
        self.commands: list[tuple[int, int]] = []  # (command, MAV_RESULT answered)
        self.texts: list[str] = []
        self.reached: list[int] = []
        self.waypoints_reached: list[int] = []  # seqs of the NAV_WAYPOINT items reached
        self.uploads = 0
        self.missions: list[list[Item]] = []  # every accepted upload's items, in order
        self.uploaded_raw: list[Any] = []  # the MISSION_ITEM_INT messages of the last upload
        self.refused_uploads = 0
        self.set_current: list[tuple[int, int]] = []  # (seq, uploads before it)
        # (north, east) once per 0.5 sim s, and where each mission item is reached: the
        # turns are on it (under load a loop's step is up to 2.5 sim s, and a track of
        # samples alone cut a waypoint's corner by 5.3 m)
        self.track: list[tuple[float, float]] = []
        self._upload: dict[str, Any] | None = None
        self._booted = time.monotonic()
        self._peer = (255, 190)

    # -- geometry ------------------------------------------------------------------------------
    def latlon(self, north: float, east: float) -> tuple[float, float]:
        lat = self.home[0] + math.degrees(north / R_EARTH)
        lon = self.home[1] + math.degrees(east / (R_EARTH * math.cos(math.radians(self.home[0]))))
        return lat, lon

    def local(self, lat: float, lon: float) -> tuple[float, float]:
        north = math.radians(lat - self.home[0]) * R_EARTH
        east = math.radians(lon - self.home[1]) * R_EARTH * math.cos(math.radians(self.home[0]))
        return north, east

    def _home_item(self) -> Item:
        return Item(0, 16, 0, 0.0, 0.0, self.home[0], self.home[1], 0.0)

    @property
    def gps_ok(self) -> bool:
        return self.sim_time >= self.gps_after

    @property
    def mode_name(self) -> str:
        return MODE_NAMES.get(self.mode, str(self.mode))

    # -- sending -------------------------------------------------------------------------------
    def send(self, msg: Any) -> None:
        try:
            self.sock.sendto(msg.pack(self.mav), self.target)
        except OSError:
            pass

    def text(self, severity: int, text: str) -> None:
        self.texts.append(text)
        self.send(self.mav.statustext_encode(severity, text.encode()[:50]))

    def ack(self, command: int, result: int) -> None:
        self.commands.append((command, result))
        self.send(self.mav.command_ack_encode(command, result, 0, 0, *self._peer))

    def heartbeat(self) -> None:
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.armed:
            base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        state = mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY
        kind = mav.MAV_TYPE_FIXED_WING if self.plane else mav.MAV_TYPE_QUADROTOR
        mode = PLANE_MODES.get(self.mode, 0) if self.plane else self.mode
        self.send(
            self.mav.heartbeat_encode(kind, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base, mode, state)
        )

    def _mode_in(self, custom_mode: int) -> int:
        """The mode (copter numbers) a ground station's ``custom_mode`` asks for."""
        if not self.plane:
            return custom_mode
        copter = {plane: copter for copter, plane in PLANE_MODES.items()}
        return copter.get(custom_mode, -1)

    def message(self, msgid: int) -> Any:
        """The message ``msgid`` as the vehicle would send it now (None: not one of ours)."""
        if msgid == 33:
            lat, lon = self.latlon(self.north, self.east) if self.gps_ok else (0.0, 0.0)
            vn, ve = self.velocity if self.gps_ok else (0.0, 0.0)
            return self.mav.global_position_int_encode(
                int(self.sim_time * 1000) & 0xFFFFFFFF,
                round(lat * 1e7),
                round(lon * 1e7),
                round((500.0 + self.alt) * 1000),
                round(self.alt * 1000),
                round(vn * 100),
                round(ve * 100),
                0,
                round(self.heading * 100) % 36000,
            )
        if msgid == 74:
            ground = math.hypot(*self.velocity)
            # a copter without an airspeed sensor: ArduPilot sends the ground speed
            airspeed = 0.0 if self.landed else self.airspeed if self.plane else ground
            return self.mav.vfr_hud_encode(
                airspeed, ground, round(self.heading) % 360, 0, 500.0 + self.alt, 0.0
            )
        if msgid == 168:
            if not self.send_wind:
                return None  # not streamed: SET_MESSAGE_INTERVAL is denied
            we, wn = self.wind
            blows_from = math.degrees(math.atan2(-we, -wn))  # -180..180, as ArduPilot
            return self.mav.wind_encode(blows_from, math.hypot(we, wn), 0.0)
        if msgid == 1:
            sensors = mav.MAV_SYS_STATUS_SENSOR_GPS | PREARM
            health = sensors if self.gps_ok else 0
            return self.mav.sys_status_encode(
                sensors, sensors, health, 0, 12000, -1, round(self.battery * 100), 0, 0, 0, 0, 0, 0
            )
        if msgid == 24:
            lat, lon = self.latlon(self.north, self.east)
            fix = 3 if self.gps_ok else 1
            return self.mav.gps_raw_int_encode(
                0, fix, round(lat * 1e7), round(lon * 1e7), 0, 100, 100, 0, 0, 10 if fix else 0
            )
        if msgid == 42:
            return self.mav.mission_current_encode(self.current, len(self.items))
        if msgid == 147:
            return self.mav.battery_status_encode(
                0, 0, 0, 0, [12000] + [65535] * 9, -1, -1, -1, round(self.battery * 100)
            )
        if msgid == 245:
            if self.landed:
                state = mav.MAV_LANDED_STATE_ON_GROUND
            elif self.mode == LAND or (self._landing_home()):
                state = mav.MAV_LANDED_STATE_LANDING
            else:
                state = mav.MAV_LANDED_STATE_IN_AIR
            return self.mav.extended_sys_state_encode(0, state)
        if msgid == 242:
            return self.mav.home_position_encode(
                round(self.home[0] * 1e7),
                round(self.home[1] * 1e7),
                500000,
                0,
                0,
                0,
                [1, 0, 0, 0],
                0,
                0,
                0,
            )
        if msgid == 148:
            return self.mav.autopilot_version_encode(
                mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
                0x04050700,
                0,
                0,
                0,
                [0] * 8,
                [0] * 8,
                [0] * 8,
                0,
                0,
                0,
            )
        return None

    # -- receiving -----------------------------------------------------------------------------
    def handle(self, msg: Any) -> None:
        kind = msg.get_type()
        self.received.append(kind)
        if kind == "HEARTBEAT":
            return
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._peer = src
            self.command(msg)
        elif kind == "REQUEST_DATA_STREAM":
            for msgid in (
                STREAM_GROUPS.get(msg.req_stream_id, ())
                if msg.req_stream_id
                else [m for group in STREAM_GROUPS.values() for m in group]
            ):
                if msg.start_stop and msg.req_message_rate > 0:
                    self.streams[msgid] = 1.0 / msg.req_message_rate
                else:
                    self.streams.pop(msgid, None)
        elif kind == "SET_MODE":
            self.set_mode(self._mode_in(msg.custom_mode), None)
        elif kind == "MISSION_COUNT" and msg.mission_type == 0:
            self._peer = src
            if time.monotonic() - self._booted < self.boot_busy or self.refuse_uploads > 0:
                self.refuse_uploads -= 1
                self.refused_uploads += 1
                self.send(self.mav.mission_ack_encode(*src, mav.MAV_MISSION_NO_SPACE, 0))
                return
            self._upload = {"count": msg.count, "items": {}, "raw": {}}
            self._request_next()
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and self._upload is not None:
            scale = 1e7 if kind == "MISSION_ITEM_INT" else 1.0
            self._upload["raw"][msg.seq] = msg
            self._upload["items"][msg.seq] = Item(
                msg.seq,
                msg.command,
                msg.frame,
                msg.param1,
                msg.param2,
                msg.x / scale,
                msg.y / scale,
                msg.z,
            )
            self._request_next()
        elif kind == "MISSION_SET_CURRENT":
            self._set_current(msg.seq)
        elif kind == "MISSION_REQUEST_LIST":
            self.send(self.mav.mission_count_encode(*src, len(self.items), 0))
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and msg.seq < len(self.items):
            it = self.items[msg.seq]
            self.send(
                self.mav.mission_item_int_encode(
                    *src, it.seq, it.frame, it.command, int(it.seq == self.current), 1,
                    it.param1, it.param2, 0, 0, round(it.lat * 1e7), round(it.lon * 1e7), it.alt, 0,
                )
            )  # fmt: skip

    def _request_next(self) -> None:
        assert self._upload is not None
        missing = [s for s in range(self._upload["count"]) if s not in self._upload["items"]]
        if missing:
            self.send(self.mav.mission_request_int_encode(*self._peer, missing[0], 0))
            return
        got = [self._upload["items"][s] for s in range(self._upload["count"])]
        self.uploaded_raw = [self._upload["raw"][s] for s in range(self._upload["count"])]
        self._upload = None
        self.items = [self._home_item(), *got[1:]]  # item 0 is always its own home
        self.missions.append(self.items)
        self.uploads += 1
        if self.current >= len(self.items):
            self.current = max(len(self.items) - 1, 0)
        self.send(self.mav.mission_ack_encode(*self._peer, mav.MAV_MISSION_ACCEPTED, 0))
        if self.mode == AUTO:
            self.text(mav.MAV_SEVERITY_INFO, "Auto mission changed")  # same index, leg restarts

    def _set_current(self, seq: int) -> bool:
        if not 0 <= seq < len(self.items):
            return False
        self.set_current.append((seq, self.uploads))
        self.current = max(seq, 1)
        self.send(self.mav.mission_current_encode(self.current, len(self.items)))
        return True

    def set_mode(self, mode: int, command: int | None) -> None:
        result = mav.MAV_RESULT_ACCEPTED
        if mode == AUTO and self.refuse_auto > 0:
            self.refuse_auto -= 1
            self.text(mav.MAV_SEVERITY_WARNING, "Mode change to AUTO failed: requires position")
            result = mav.MAV_RESULT_FAILED
        elif mode == AUTO and not self.gps_ok:
            self.text(mav.MAV_SEVERITY_WARNING, "Mode change to AUTO failed: requires position")
            result = mav.MAV_RESULT_FAILED
        elif mode not in MODE_NAMES:
            result = mav.MAV_RESULT_UNSUPPORTED
        else:
            if mode == AUTO and self.mode != AUTO and self.current == 0:
                self.current = 1
            self.mode = mode
        if command is not None:
            self.ack(command, result)

    def command(self, msg: Any) -> None:
        c = msg.command
        if c == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 == 1:
                if not self.gps_ok:
                    self.text(mav.MAV_SEVERITY_CRITICAL, "PreArm: Need 3D Fix")
                    self.ack(c, mav.MAV_RESULT_FAILED)
                    return
                self.armed = True
                self.text(mav.MAV_SEVERITY_INFO, "Arming motors")
            elif self.landed or msg.param2 == 21196:
                self.armed = False
            else:
                self.ack(c, mav.MAV_RESULT_FAILED)
                return
            self.ack(c, mav.MAV_RESULT_ACCEPTED)
        elif c == mav.MAV_CMD_DO_SET_MODE:
            self.set_mode(self._mode_in(int(msg.param2)), c)
        elif c == mav.MAV_CMD_MISSION_START:
            if self.mode != AUTO or not self.armed:
                self.ack(c, mav.MAV_RESULT_FAILED)
            else:
                self.current = max(self.current, 1)
                self.ack(c, mav.MAV_RESULT_ACCEPTED)
        elif c == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self.set_mode(RTL, c)
        elif c == mav.MAV_CMD_DO_SET_MISSION_CURRENT:
            ok = self._set_current(int(msg.param1))
            self.ack(c, mav.MAV_RESULT_ACCEPTED if ok else mav.MAV_RESULT_DENIED)
        elif c == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            interval = msg.param2
            if interval < 0:
                self.streams.pop(int(msg.param1), None)
            elif self.message(int(msg.param1)) is None:
                self.ack(c, mav.MAV_RESULT_DENIED)
                return
            else:
                self.streams[int(msg.param1)] = interval / 1e6 if interval > 0 else 1.0
            self.ack(c, mav.MAV_RESULT_ACCEPTED)
        elif c in (mav.MAV_CMD_REQUEST_MESSAGE, mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            msgid = 148 if c == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES else int(msg.param1)
            out = self.message(msgid)
            self.ack(c, mav.MAV_RESULT_ACCEPTED if out is not None else mav.MAV_RESULT_DENIED)
            if out is not None:
                self.send(out)
        else:
            self.ack(c, mav.MAV_RESULT_UNSUPPORTED)

    # -- flying --------------------------------------------------------------------------------
    @property
    def air_velocity(self) -> tuple[float, float]:
        """Velocity through the air (north, east): the ground velocity less the wind."""
        return self.velocity[0] - self.wind[1], self.velocity[1] - self.wind[0]

    @property
    def airspeed(self) -> float:
        return math.hypot(*self.air_velocity)

    @property
    def heading(self) -> float:
        """Degrees true the nose points: a plane's along the air velocity (north if none),
        a copter's where it was turned (its last leg)."""
        if not self.plane:
            return self.yaw
        an, ae = self.air_velocity
        return math.degrees(math.atan2(ae, an)) % 360.0 if (an or ae) else 0.0

    def _ground_speed(self, un: float, ue: float) -> float:
        """Speed over the ground along the unit direction ``(un, ue)`` at ``speed``
        through the air in the wind (the wind triangle)."""
        we, wn = self.wind
        along, across = wn * un + we * ue, wn * ue - we * un
        return along + math.sqrt(max(self.speed**2 - across**2, 0.0))

    def _landing_home(self) -> bool:
        return self.mode == RTL and math.hypot(self.north, self.east) < 1.0

    def _fly_to(self, north: float, east: float, alt: float, dt: float) -> bool:
        """Fly straight towards a point; True once within 2 m of it."""
        dn, de, da = north - self.north, east - self.east, alt - self.alt
        flat = math.hypot(dn, de)
        dist = math.sqrt(flat * flat + da * da)
        speed = self.speed
        if self.wind != (0.0, 0.0) and flat > 1e-9:  # straight over the ground, crabbing
            speed = self._ground_speed(dn / flat, de / flat)
        step = speed * dt
        if flat > 1e-9:  # the leg's velocity, also in the step that arrives
            horizontal = speed * flat / dist
            self.velocity = (horizontal * dn / flat, horizontal * de / flat)
            self.yaw = math.degrees(math.atan2(de, dn)) % 360.0  # facing where it goes
        if dist <= max(step, 1e-9):
            self.north, self.east, self.alt = north, east, alt
        else:
            f = step / dist
            self.north, self.east, self.alt = (
                self.north + dn * f,
                self.east + de * f,
                self.alt + da * f,
            )
        return (
            math.sqrt((north - self.north) ** 2 + (east - self.east) ** 2) < 2.0
            and abs(alt - self.alt) < 1.0
        )

    def _land(self, dt: float) -> None:
        self.alt = max(self.alt - 3.0 * dt, 0.0)
        if self.alt == 0.0:
            self.landed, self.armed = True, False
            self.text(mav.MAV_SEVERITY_INFO, "Disarming motors")

    def _next_item(self) -> None:
        self.reached.append(self.current)
        self.track.append((self.north, self.east))
        if self.items[self.current].command == 16:
            self.waypoints_reached.append(self.items[self.current].seq)
        self.send(self.mav.mission_item_reached_encode(self.current))
        self.current += 1
        self.send(self.mav.mission_current_encode(self.current, len(self.items)))

    def step(self, dt: float) -> None:
        self.sim_time += dt
        self.velocity = (0.0, 0.0)  # unless it flies a leg this step (hover, climb, land)
        if self.armed:
            self.battery = max(self.battery - self.battery_per_s * dt, 0.0)
        if not self.armed:
            return
        if self.mode == AUTO and 0 < self.current < len(self.items):
            it = self.items[self.current]
            if it.command == 22:  # takeoff
                self.landed = False
                self.alt = min(self.alt + 5.0 * dt, it.alt)
                if self.alt >= it.alt - 0.5:
                    self._next_item()
            elif it.command == 178:  # DO_CHANGE_SPEED
                if it.param2 > 0:
                    self.speed = it.param2
                self.current += 1
            elif it.command == 16 and not self.landed:
                north, east = self.local(it.lat, it.lon)
                if self._fly_to(north, east, it.alt, dt):
                    self._next_item()
            elif it.command == 17 and not self.landed:  # LOITER_UNLIM: there, and stay
                north, east = self.local(it.lat, it.lon)
                self._fly_to(north, east, it.alt, dt)
            elif it.command == 20 and not self.landed:
                if math.hypot(self.north, self.east) > 1.0:
                    self._fly_to(0.0, 0.0, self.alt, dt)
                else:
                    self._land(dt)
                    if self.landed:
                        self._next_item()
        elif self.mode in (RTL, LAND) and not self.landed:
            if self.mode == RTL and math.hypot(self.north, self.east) > 1.0:
                self._fly_to(0.0, 0.0, self.alt, dt)
            else:
                self._land(dt)

    def run(self) -> None:
        last = time.monotonic()
        last_beat = last_track = 0.0
        last_prearm = -math.inf
        while not self.stop_event.is_set():
            try:
                data = self.sock.recv(65536)
            except (TimeoutError, OSError):
                data = b""
            with self.lock:
                try:
                    for msg in self.mav.parse_buffer(data) or []:
                        self.handle(msg)
                except mav.MAVError:
                    pass
                now = time.monotonic()
                self.step(min(now - last, 0.1) * self.timescale)
                last = now
                if now - last_beat >= 0.5:
                    self.heartbeat()
                    last_beat = now
                if self.streams and not self.gps_ok and self.sim_time - last_prearm >= 30.0:
                    self.text(mav.MAV_SEVERITY_CRITICAL, "PreArm: Need 3D Fix")  # as ArduPilot
                    last_prearm = self.sim_time
                if self.sim_time - last_track >= 0.5:
                    self.track.append((self.north, self.east))
                    last_track = self.sim_time
                for msgid, interval in list(self.streams.items()):
                    if not self.silent and now - self.last_sent.get(msgid, 0.0) >= interval:
                        out = self.message(msgid)
                        if out is not None:
                            self.send(out)
                        self.last_sent[msgid] = now

    def fast_forward(self, timescale: float) -> None:
        """Fly on at ``timescale`` from now (a test's part that needs no real-time pace)."""
        with self.lock:
            self.timescale = timescale

    def close(self) -> None:
        self.stop_event.set()
        self.join(2.0)
        self.sock.close()
